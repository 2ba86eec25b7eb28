//! Hand-over cues (seed 001) from a separate publisher process reach the
//! kernel's host link over iceoryx2 (`tandem/<instance>/handover`), are
//! validated there (a cue that is not 0/1 or a non-finite force is refused
//! with its reason), and the kernel's hand-over trust grades them as seed 001
//! Table III does.
//!
//! The publisher process is this test binary itself, re-run with
//! `TANDEM_HANDOVER_PUBLISH=<instance>` (see [`publisher_process`]).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant as StdInstant};
use tandem_hal::msg::{HandoverCues, HostMessage};
use tandem_hal::HostLink;
use tandem_hostio::link::{
    monotonic_now, Channel, Endpoint, HostLinkConfig, IoxHostLink, IpcConfig, LinkError,
    RejectReason,
};
use tandem_kernel::trust::{HandoverConfig, HandoverDecision, HandoverTrust, TrustLevel};

const ENV: &str = "TANDEM_HANDOVER_PUBLISH";

/// Table III rows as cues: (pose cues set of 3, z, τ printed, level).
const ROWS: [(u8, f64, f64, TrustLevel); 6] = [
    (3, 0.8, 0.8, TrustLevel::VeryHigh),
    (2, 0.8, 0.536, TrustLevel::High),
    (2, 0.25, 0.168, TrustLevel::VeryLow),
    (0, 1.0, 0.0, TrustLevel::VeryLow),
    (2, 0.5, 0.335, TrustLevel::VeryLow),
    (2, 0.95, 0.637, TrustLevel::High),
];

fn cues(sequence: u32, n: u8, force: f64) -> HandoverCues {
    HandoverCues {
        stamp: monotonic_now(),
        sequence,
        is_holding_object: 1,
        arm_extended: u8::from(n >= 1),
        palm_downward: u8::from(n >= 2),
        held_at_end: u8::from(n >= 3),
        force,
    }
}

/// The publisher: when run as the child (env set), wait for the kernel's
/// subscriber, send a bad cue, a non-finite force, then the six rows of
/// Table III, 5 ms apart.
#[test]
fn publisher_process() {
    let Ok(instance) = std::env::var(ENV) else {
        return; // not the child
    };
    let ipc = IpcConfig::new(&instance).unwrap();
    let endpoint = Endpoint::open(&ipc, "tandem-handover-cues").unwrap();
    let mut tx = endpoint.sender::<HandoverCues>(Channel::Handover).unwrap();
    let t0 = StdInstant::now();
    while tx.service().subscribers() == 0 {
        assert!(t0.elapsed() < Duration::from_secs(10), "no subscriber");
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut seq = 1;
    let mut bad = cues(seq, 3, 0.8);
    bad.palm_downward = 7;
    tx.send(&bad).unwrap();
    seq += 1;
    std::thread::sleep(Duration::from_millis(5));
    tx.send(&cues(seq, 3, f64::NAN)).unwrap();
    for (n, z, _, _) in ROWS {
        seq += 1;
        std::thread::sleep(Duration::from_millis(5));
        tx.send(&cues(seq, n, z)).unwrap();
    }
    std::thread::sleep(Duration::from_millis(200));
}

#[test]
fn handover_cues_cross_the_host_link_and_grade_as_table_iii() {
    if std::env::var(ENV).is_ok() {
        return; // the child runs only `publisher_process`
    }
    let instance = format!("handover-{}", std::process::id());
    let ipc = IpcConfig::new(&instance).unwrap();
    let mut link = IoxHostLink::open(&ipc, HostLinkConfig::default()).unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "publisher_process",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(ENV, &instance)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut got = Vec::new();
    let mut rejected = Vec::new();
    let t0 = StdInstant::now();
    while got.len() < ROWS.len() && t0.elapsed() < Duration::from_secs(15) {
        link.begin_tick();
        loop {
            match link.poll() {
                Ok(Some(HostMessage::Handover(c))) => got.push(c),
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(LinkError::Rejected { channel, reason }) => rejected.push((channel, reason)),
                Err(e) => panic!("{e}"),
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let status = child.wait().unwrap();
    assert!(status.success(), "publisher process failed");
    assert_eq!(
        rejected,
        vec![
            (Channel::Handover, RejectReason::BadCode),
            (Channel::Handover, RejectReason::NonFinite)
        ]
    );
    assert_eq!(got.len(), ROWS.len(), "{got:?}");
    let s = link.stats();
    assert_eq!(s.handover.accepted, 6);
    assert_eq!(s.handover.rejected_total(), 2);
    // The kernel's hand-over trust grades what arrived as Table III.
    let mut trust = HandoverTrust::new(HandoverConfig::default()).unwrap();
    for (i, (c, (_, z, product, level))) in got.iter().zip(ROWS).enumerate() {
        assert_eq!(c.force, z);
        let a = trust.update(c);
        // Sequence numbers 3.. after the two refused ones: the first accepted
        // cue starts the kernel's order check afresh.
        assert_eq!(a.rejected, None, "row {i}");
        assert!((a.tau - product).abs() <= 0.005, "row {i}: {}", a.tau);
        assert_eq!(a.level, level, "row {i}");
        assert_eq!(
            a.decision == HandoverDecision::Grab,
            level >= TrustLevel::High,
            "row {i}"
        );
    }
}
