//! Malformed payloads from another process are rejected and counted at the
//! host link, per reason; a service with other QoS or another type is a clear
//! error when the host link opens.

mod common;
use common::*;
use iceoryx2::prelude::*;
use std::time::Duration;
use tandem_hostio::link::{HostLinkConfig, IoxHostLink, IpcConfig, LinkError, RejectReason};

#[test]
fn scripted_faults_are_rejected_with_their_reasons() {
    let inst = instance("bad");
    let ipc = IpcConfig::new(&inst).unwrap();
    let mut kernel = Consumer::open(&ipc);
    let mut inject = tandem(&["inject-faults", "--instance", &inst], &[]);
    let mut status = None;
    kernel.pump_until(Duration::from_secs(20), |_| {
        status = inject.child.try_wait().ok().flatten();
        status.is_some()
    });
    assert!(
        status.is_some_and(|s| s.success()),
        "inject: {:?}",
        inject.stderr_lines()
    );
    kernel.pump_for(Duration::from_millis(50));

    // The script (tandem_cli::commands::inject_faults::vision_fault_script), listed
    // independently: 5 good messages and one of each fault.
    let s = kernel.link.stats().vision;
    let expected = [
        (RejectReason::NonFinite, 1),
        (RejectReason::OutOfRange, 2), // direction 4 rad; inliers > tracked
        (RejectReason::Duplicate, 1),
        (RejectReason::StampNotIncreasing, 1),
        (RejectReason::TypeMismatch, 1),
        (RejectReason::SequenceGap, 1),
        (RejectReason::Padding, 1),
        (RejectReason::StampInFuture, 1),
    ];
    for (reason, n) in expected {
        assert_eq!(s.rejected_for(reason), n, "{reason}: {s:?}");
    }
    assert_eq!(s.rejected_total(), 9, "{s:?}");
    assert_eq!(s.accepted, 5, "{s:?}");
    assert_eq!(s.lost, 2, "sequence 7 and 8 never came");
    let seqs: Vec<u32> = kernel.vision.iter().map(|(_, v)| v.sequence).collect();
    assert_eq!(seqs, vec![0, 1, 6, 10, 13]);
    assert!(kernel
        .vision
        .iter()
        .all(|(_, v)| v.mean_flow[0].is_finite()));
    // Each rejection was also reported to the caller of poll().
    assert_eq!(kernel.rejected.len(), 9);
    assert!(kernel
        .rejected
        .iter()
        .all(|e| matches!(e, LinkError::Rejected { .. })));
    assert!(kernel.errors.is_empty(), "{:?}", kernel.errors);
}

#[test]
fn host_link_prints_the_counters_per_channel_and_reason() {
    let inst = instance("hlc");
    let mut link = tandem(&["host-link", "--instance", &inst, "--duration", "30"], &[]);
    // Up: its first once-a-second line.
    let t0 = std::time::Instant::now();
    let mut seen = Vec::new();
    while seen.is_empty() && t0.elapsed() < Duration::from_secs(20) {
        seen.extend(link.stdout_lines());
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!seen.is_empty(), "host-link printed nothing");
    let mut inject = tandem(&["inject-faults", "--instance", &inst], &[]);
    let status = inject.wait_exit(Duration::from_secs(20));
    assert!(
        status.is_some_and(|s| s.success()),
        "{:?}",
        inject.stderr_lines()
    );
    // Stopped by SIGTERM: it prints its final counts.
    std::thread::sleep(Duration::from_millis(1500));
    unsafe { libc::kill(link.child.id() as i32, libc::SIGTERM) };
    let status = link.wait_exit(Duration::from_secs(20));
    assert!(
        status.is_some_and(|s| s.success()),
        "{:?}",
        link.stderr_lines()
    );
    seen.extend(link.stdout_lines());
    let last = seen
        .iter()
        .rev()
        .find(|l| l.starts_with("counters "))
        .expect("a counters line");
    // The same script as above, by name (ipc_malformed's first test lists it).
    for want in [
        "link.vision.accepted=5",
        "link.vision.rejected=9",
        "link.vision.lost=2",
        "link.reject.non-finite=1",
        "link.reject.out-of-range=2",
        "link.reject.duplicate=1",
        "link.reject.stamp-not-increasing=1",
        "link.reject.type-mismatch=1",
        "link.reject.sequence-gap=1",
        "link.reject.padding=1",
        "link.reject.stamp-in-future=1",
        "link.operator.rejected=0",
    ] {
        assert!(
            last.split_whitespace().any(|w| w == want),
            "{want} in {last}"
        );
    }
}

fn foreign_node(ipc: &IpcConfig) -> Node<ipc::Service> {
    NodeBuilder::new()
        .config(ipc.iceoryx())
        .create::<ipc::Service>()
        .unwrap()
}

#[test]
fn a_service_with_safe_overflow_off_is_a_clear_qos_error() {
    use tandem_hostio::link::{Channel, Wire, WireHeader};
    let inst = instance("qos");
    let ipc = IpcConfig::new(&inst).unwrap();
    let node = foreign_node(&ipc);
    // Everything as tandem's, except safe overflow.
    let q = Channel::Vision.qos();
    let _svc = node
        .service_builder(&ipc.service_name(Channel::Vision).unwrap())
        .publish_subscribe::<Wire<tandem_hal::msg::VisionSummary>>()
        .user_header::<WireHeader>()
        .subscriber_max_buffer_size(q.buffer)
        .history_size(q.history)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .enable_safe_overflow(false)
        .create()
        .unwrap();
    let err = IoxHostLink::open(&ipc, HostLinkConfig::default()).unwrap_err();
    assert!(matches!(err, LinkError::QosMismatch { .. }), "{err:?}");
    let text = err.to_string();
    assert!(
        text.contains(&format!("tandem/{inst}/vision")) && text.contains("safe overflow off"),
        "{text}"
    );
}

#[test]
fn a_service_with_another_payload_type_is_a_clear_error() {
    use tandem_hostio::link::Channel;
    let inst = instance("type");
    let ipc = IpcConfig::new(&inst).unwrap();
    let node = foreign_node(&ipc);
    let _svc = node
        .service_builder(&ipc.service_name(Channel::Planner).unwrap())
        .publish_subscribe::<u64>()
        .create()
        .unwrap();
    let err = IoxHostLink::open(&ipc, HostLinkConfig::default()).unwrap_err();
    assert!(matches!(err, LinkError::QosMismatch { .. }), "{err:?}");
    assert!(err.to_string().contains("another payload"), "{err}");
}

/// Plan layout 2 over iceoryx2 (design §11): an 8-DoF, 16-constraint plan
/// is delivered whole; each malformed layout field is rejected at the host
/// link with its reason and counted; layout 1 still passes.
#[test]
fn plan_layouts_cross_the_plan_channel_and_bad_ones_are_counted() {
    use tandem_hal::msg::{constraint_kind, plan_layout, PlannerMessage, PLAN_CAPACITY};
    use tandem_hostio::link::{monotonic_now, Channel, Endpoint};
    let inst = instance("layout");
    let ipc = IpcConfig::new(&inst).unwrap();
    let mut kernel = Consumer::open(&ipc);
    let endpoint = Endpoint::open(&ipc, "test-planner").unwrap();
    let mut tx = endpoint.sender::<PlannerMessage>(Channel::Planner).unwrap();
    let mut good = PlannerMessage {
        mode: 255,
        layout: plan_layout::DOFS,
        n_dofs: 8,
        n_constraints: PLAN_CAPACITY as u8,
        ..PlannerMessage::default()
    };
    for (i, c) in good.constraints.iter_mut().enumerate() {
        c.time = 0.1 * (i + 1) as f64;
        c.kind = [constraint_kind::PARTIAL; 8];
        c.position = [0.01 * i as f64; 8];
    }
    let layout1 = PlannerMessage {
        mode: 255,
        n_constraints: 1,
        constraints: {
            let mut c = good.constraints;
            c[0] = tandem_hal::msg::PlanConstraint::task(
                0.5,
                [constraint_kind::FULL; 4],
                [0.1, 0.0, 0.0, 0.0],
                [0.0; 4],
                [0.0; 4],
            );
            c
        },
        ..PlannerMessage::default()
    };
    let mut bad_layout = good;
    bad_layout.layout = 9;
    let mut bad_dofs = good;
    bad_dofs.n_dofs = 9;
    let mut too_many = layout1;
    too_many.n_constraints = 9;
    let mut beyond = good;
    beyond.n_dofs = 5;
    let mut nan = good;
    nan.constraints[15].position[7] = f64::NAN;
    let script = [good, bad_layout, bad_dofs, too_many, beyond, nan, layout1];
    for (seq, m) in script.iter().enumerate() {
        let m = PlannerMessage {
            sequence: seq as u32,
            stamp: monotonic_now(),
            ..*m
        };
        tx.send(&m).unwrap();
        kernel.pump_for(Duration::from_millis(5));
    }
    kernel.pump_until(Duration::from_secs(5), |k| {
        k.plans.len() + k.rejected.len() >= script.len()
    });
    let s = kernel.link.stats().planner;
    assert_eq!(s.accepted, 2, "{s:?}");
    assert_eq!(s.rejected_for(RejectReason::BadCode), 1, "{s:?}");
    assert_eq!(s.rejected_for(RejectReason::OutOfRange), 2, "{s:?}");
    assert_eq!(s.rejected_for(RejectReason::Padding), 1, "{s:?}");
    assert_eq!(s.rejected_for(RejectReason::NonFinite), 1, "{s:?}");
    assert_eq!(s.rejected_total(), 5, "{s:?}");
    let layouts: Vec<(u8, u8, u8)> = kernel
        .plans
        .iter()
        .map(|(_, p)| (p.layout, p.n_dofs, p.n_constraints))
        .collect();
    assert_eq!(layouts, vec![(2, 8, 16), (1, 0, 1)]);
    assert_eq!(kernel.plans[0].1.constraints[15].position[7], 0.15);
}
