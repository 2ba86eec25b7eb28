//! The node emulation as a third-party master sees it, without a VM: the
//! plant loop in a thread on a shared-memory bus, a raw-frame master on
//! another attachment. Frames are handled in order, so an SDO read after a
//! SYNC sees the step that SYNC caused; waits are hang guards only.

use super::od::{self, VENDOR_ID};
use super::plant::{run, PlantOptions};
use crate::bus::shm::{path_for, ShmPort};
use crate::bus::{BusChoice, BusPort};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tandem_canopen::sdo::{AbortCode, Request, Response};
use tandem_canopen::{
    cia402, decode_parts, emcy_code, BusFrame, JointRpdo, Message, NmtCommand, NmtState, Node,
};
use tandem_hal::DriveState;

const GUARD: Duration = Duration::from_secs(20);

struct Rig {
    port: ShmPort,
    name: String,
    stop: Arc<AtomicBool>,
    plant: Option<std::thread::JoinHandle<anyhow::Result<super::plant::PlantStats>>>,
    counter: u8,
}

impl Drop for Rig {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(p) = self.plant.take() {
            let _ = p.join();
        }
        let _ = std::fs::remove_file(path_for(&self.name));
    }
}

impl Rig {
    fn new(tag: &str) -> Rig {
        let name = format!("test-node-{tag}-{}", std::process::id());
        let port = ShmPort::open(&name).unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let opts = PlantOptions {
            joints: 2,
            initial_positions: vec![0.1, 0.2],
            stop: Some(stop.clone()),
            ..PlantOptions::default()
        };
        let bus = BusChoice::Shm(name.clone());
        let plant = std::thread::spawn(move || run(&bus, &opts));
        let mut rig = Rig {
            port,
            name,
            stop,
            plant: Some(plant),
            counter: 0,
        };
        // Every node boots.
        for id in [1u8, 2, 0x10] {
            rig.expect(|m| {
                matches!(m, Message::Heartbeat { node, state: NmtState::BootUp } if node.id() == id)
                    .then_some(())
            });
        }
        rig
    }

    /// Forget every frame received so far (another master's traffic).
    fn flush(&mut self) {
        while let Some(_f) = self.port.try_recv().unwrap_or(None) {}
    }

    fn send(&mut self, m: Message) {
        let f: BusFrame = m.to_frame().unwrap();
        self.port.send(&f).unwrap();
    }

    fn raw(&mut self, cob: u16, data: &[u8]) {
        self.port
            .send(&BusFrame::standard(cob, data).unwrap())
            .unwrap();
    }

    /// The first message `f` accepts (others skipped), within the hang guard.
    fn expect<T>(&mut self, mut f: impl FnMut(&Message) -> Option<T>) -> T {
        let end = Instant::now() + GUARD;
        loop {
            while let Some(frame) = self.port.try_recv().unwrap_or(None) {
                let m = decode_parts(
                    embedded_can::Frame::id(&frame),
                    embedded_can::Frame::is_remote_frame(&frame),
                    frame.is_fd(),
                    embedded_can::Frame::data(&frame),
                );
                if let Some(t) = m.ok().as_ref().and_then(&mut f) {
                    return t;
                }
            }
            assert!(
                Instant::now() < end,
                "hang guard: no expected frame in {GUARD:?}"
            );
            let _ = self.port.wait(Duration::from_millis(5));
        }
    }

    fn sdo(&mut self, node: u8, r: Request) -> Response {
        self.send(Message::SdoRequest {
            node,
            data: r.encode(),
        });
        self.expect(|m| match *m {
            Message::SdoResponse { node: n, data } if n == node => Response::decode(&data).ok(),
            _ => None,
        })
    }

    fn upload(&mut self, node: u8, index: u16, sub: u8) -> Result<Vec<u8>, AbortCode> {
        match self.sdo(node, Request::InitiateUpload { index, sub }) {
            Response::UploadExpedited { data, len, .. } => Ok(data[..len as usize].to_vec()),
            Response::UploadSegmented { size, .. } => {
                let mut v = vec![];
                let mut toggle = false;
                loop {
                    match self.sdo(node, Request::UploadSegment { toggle }) {
                        Response::UploadSegment {
                            data, len, last, ..
                        } => {
                            v.extend_from_slice(&data[..len as usize]);
                            if last {
                                assert_eq!(v.len(), size as usize);
                                return Ok(v);
                            }
                        }
                        Response::Abort { code, .. } => return Err(code),
                        other => panic!("{other:?}"),
                    }
                    toggle = !toggle;
                }
            }
            Response::Abort { code, .. } => Err(code),
            other => panic!("{other:?}"),
        }
    }

    fn u32_of(&mut self, node: u8, index: u16, sub: u8) -> u32 {
        let v = self.upload(node, index, sub).unwrap();
        let mut b = [0u8; 4];
        b[..v.len()].copy_from_slice(&v);
        u32::from_le_bytes(b)
    }

    fn download(&mut self, node: u8, index: u16, sub: u8, v: &[u8]) -> Result<(), AbortCode> {
        match self.sdo(node, Request::expedited_download(index, sub, v)) {
            Response::DownloadInitiated { .. } => Ok(()),
            Response::Abort { code, .. } => Err(code),
            other => panic!("{other:?}"),
        }
    }

    fn segmented_download(
        &mut self,
        node: u8,
        index: u16,
        sub: u8,
        v: &[u8],
    ) -> Result<(), AbortCode> {
        let init = Request::InitiateDownload {
            index,
            sub,
            data: [0; 4],
            len: 0,
            size: Some(v.len() as u32),
        };
        match self.sdo(node, init) {
            Response::DownloadInitiated { .. } => {}
            Response::Abort { code, .. } => return Err(code),
            other => panic!("{other:?}"),
        }
        let mut toggle = false;
        let chunks: Vec<&[u8]> = v.chunks(7).collect();
        for (k, c) in chunks.iter().enumerate() {
            let mut data = [0u8; 7];
            data[..c.len()].copy_from_slice(c);
            let seg = Request::DownloadSegment {
                toggle,
                data,
                len: c.len() as u8,
                last: k + 1 == chunks.len(),
            };
            match self.sdo(node, seg) {
                Response::DownloadSegment { toggle: t } => assert_eq!(t, toggle),
                Response::Abort { code, .. } => return Err(code),
                other => panic!("{other:?}"),
            }
            toggle = !toggle;
        }
        Ok(())
    }

    fn nmt(&mut self, command: NmtCommand, node: u8) {
        self.send(Message::Nmt { command, node });
    }

    /// One SYNC; waits for the TPDO of `joint` when `tpdo` (operational),
    /// else for an SDO round trip (the step is done then).
    fn sync(&mut self, joint: u8, tpdo: bool) -> Option<u16> {
        self.counter = self.counter % 240 + 1;
        let c = self.counter;
        self.send(Message::Sync(Some(c)));
        if tpdo {
            Some(self.expect(|m| match *m {
                Message::Tpdo { joint: j, pdo }
                    if j == joint && cia402::sync_echo(pdo.statusword) == c % 4 =>
                {
                    Some(pdo.statusword)
                }
                _ => None,
            }))
        } else {
            let _ = self.upload(joint + 1, 0x1000, 0);
            None
        }
    }

    fn statusword(&mut self, node: u8) -> u16 {
        self.u32_of(node, 0x6041, 0) as u16
    }

    fn state(&mut self, node: u8) -> DriveState {
        let sw = self.statusword(node);
        cia402::state_from_statusword(sw).unwrap()
    }

    /// The CiA 402 enable sequence by SDO alone (controlword 0x6040), one SYNC per step.
    fn enable_by_sdo(&mut self, node: u8) {
        for cw in [0x80u16, 0x06, 0x07, 0x0F] {
            self.download(node, 0x6040, 0, &cw.to_le_bytes()).unwrap();
            self.sync(node - 1, false);
        }
        assert_eq!(self.state(node), DriveState::OperationEnabled);
    }
}

#[test]
fn sdo_reads_and_writes_every_kind_of_object() {
    let mut r = Rig::new("sdo");
    assert_eq!(r.u32_of(1, 0x1000, 0), od::DRIVE_DEVICE_TYPE);
    assert_eq!(r.u32_of(0x10, 0x1000, 0), od::FT_DEVICE_TYPE);
    assert_eq!(r.u32_of(2, 0x1018, 0), 4);
    assert_eq!(r.u32_of(2, 0x1018, 1), VENDOR_ID);
    assert_eq!(r.u32_of(2, 0x1018, 4), 2);
    assert_eq!(r.u32_of(1, 0x1017, 0), 100);
    // Segmented upload: the device name.
    let name = r.upload(1, 0x1008, 0).unwrap();
    assert_eq!(
        String::from_utf8(name).unwrap(),
        "tandem CiA 402 drive (simulated)"
    );
    // Mapping as CiA 301 reads it.
    assert_eq!(r.u32_of(1, 0x1A00, 0), 4);
    for (k, e) in od::DRIVE_TPDO1.iter().enumerate() {
        assert_eq!(r.u32_of(1, 0x1A00, k as u8 + 1), *e);
    }
    for (k, e) in od::DRIVE_RPDO1.iter().enumerate() {
        assert_eq!(r.u32_of(1, 0x1600, k as u8 + 1), *e);
    }
    assert_eq!(r.u32_of(1, 0x1400, 1), 0x201);
    assert_eq!(r.u32_of(1, 0x1801, 1), 0x8000_0281);
    // Position 0.2 m = 200000 µm; limits ±3 m; following error window 5 cm.
    assert_eq!(r.u32_of(2, 0x6064, 0) as i32, 200_000);
    assert_eq!(r.u32_of(2, 0x607D, 1) as i32, -3_000_000);
    assert_eq!(r.u32_of(2, 0x6065, 0), 50_000);
    assert_eq!(r.u32_of(2, 0x6061, 0), 8);
    assert_eq!(r.u32_of(2, 0x6007, 0), 1);
    // Expedited and segmented downloads, read back.
    r.download(1, 0x1017, 0, &250u16.to_le_bytes()).unwrap();
    assert_eq!(r.u32_of(1, 0x1017, 0), 250);
    r.segmented_download(1, 0x607F, 0, &1_500_000u32.to_le_bytes())
        .unwrap();
    assert_eq!(r.u32_of(1, 0x6080, 0), 1_500_000);
    r.download(1, 0x6007, 0, &3i16.to_le_bytes()).unwrap();
    assert_eq!(r.u32_of(1, 0x6007, 0), 3);
    // Abort codes.
    let err = |r: Result<(), AbortCode>| r.unwrap_err();
    assert_eq!(r.upload(1, 0x1234, 0), Err(AbortCode::NO_OBJECT));
    assert_eq!(r.upload(1, 0x1018, 9), Err(AbortCode::NO_SUBINDEX));
    assert_eq!(r.upload(1, 0x2100, 0), Err(AbortCode::WRITE_ONLY));
    assert_eq!(r.upload(0x10, 0x6041, 0), Err(AbortCode::NO_OBJECT));
    assert_eq!(
        err(r.download(1, 0x1000, 0, &[1, 2, 3, 4])),
        AbortCode::READ_ONLY
    );
    assert_eq!(err(r.download(1, 0x6041, 0, &[1, 2])), AbortCode::READ_ONLY);
    assert_eq!(
        err(r.download(1, 0x1017, 0, &[1])),
        AbortCode::LENGTH_TOO_LOW
    );
    assert_eq!(
        err(r.download(1, 0x1017, 0, &[1, 2, 3])),
        AbortCode::LENGTH_TOO_HIGH
    );
    assert_eq!(
        err(r.download(1, 0x6007, 0, &4i16.to_le_bytes())),
        AbortCode::VALUE_TOO_HIGH
    );
    assert_eq!(
        err(r.download(1, 0x6060, 0, &[1])),
        AbortCode::INVALID_VALUE
    );
    assert_eq!(
        err(r.download(1, 0x607A, 0, &3_000_001i32.to_le_bytes())),
        AbortCode::VALUE_TOO_HIGH
    );
    assert_eq!(
        err(r.download(1, 0x607D, 2, &(-4_000_000i32).to_le_bytes())),
        AbortCode::MAX_BELOW_MIN
    );
    assert_eq!(
        err(r.download(1, 0x1400, 1, &0x0000_0301u32.to_le_bytes())),
        AbortCode::INVALID_VALUE
    );
    // Toggle error and an unknown command specifier.
    assert!(matches!(
        r.sdo(
            1,
            Request::InitiateUpload {
                index: 0x1008,
                sub: 0
            }
        ),
        Response::UploadSegmented { .. }
    ));
    assert!(matches!(
        r.sdo(1, Request::UploadSegment { toggle: true }),
        Response::Abort {
            code: AbortCode::TOGGLE,
            ..
        }
    ));
    r.send(Message::SdoRequest {
        node: 1,
        data: [0xE0, 0, 0x10, 0, 0, 0, 0, 0],
    });
    let resp = r.expect(|m| match *m {
        Message::SdoResponse { node: 1, data } => Response::decode(&data).ok(),
        _ => None,
    });
    assert_eq!(
        resp,
        Response::Abort {
            index: 0x1000,
            sub: 0,
            code: AbortCode::COMMAND
        }
    );
    // A segmented download the client leaves: timeout abort.
    let init = Request::InitiateDownload {
        index: 0x1017,
        sub: 0,
        data: [0; 4],
        len: 0,
        size: Some(2),
    };
    assert!(matches!(r.sdo(1, init), Response::DownloadInitiated { .. }));
    let resp = r.expect(|m| match *m {
        Message::SdoResponse { node: 1, data } => Response::decode(&data).ok(),
        _ => None,
    });
    assert_eq!(
        resp,
        Response::Abort {
            index: 0x1017,
            sub: 0,
            code: AbortCode::TIMEOUT
        }
    );
    // A short SDO frame is no request: no answer, and the server still works.
    r.raw(0x601, &[0x40, 0x00, 0x10]);
    assert_eq!(r.u32_of(1, 0x1000, 0), od::DRIVE_DEVICE_TYPE);
}

#[test]
fn pdo_mapping_follows_the_cia_301_procedure() {
    let mut r = Rig::new("map");
    let w = |v: u32| v.to_le_bytes();
    // Entries can change only with the mapping disabled.
    assert_eq!(
        r.download(1, 0x1A00, 1, &w(0x6041_0010)),
        Err(AbortCode::UNSUPPORTED_ACCESS)
    );
    r.download(1, 0x1800, 1, &w(0x8000_0181)).unwrap();
    r.download(1, 0x1A00, 0, &[0]).unwrap();
    assert_eq!(
        r.download(1, 0x1A00, 1, &w(0x6040_0010)),
        Err(AbortCode::NOT_MAPPABLE)
    );
    assert_eq!(
        r.download(1, 0x1A00, 1, &w(0x6041_0020)),
        Err(AbortCode::NOT_MAPPABLE)
    );
    assert_eq!(
        r.download(1, 0x1A00, 1, &w(0x1234_0010)),
        Err(AbortCode::NO_OBJECT)
    );
    assert_eq!(
        r.download(1, 0x1600, 1, &w(0x6041_0010)),
        Err(AbortCode::UNSUPPORTED_ACCESS)
    );
    r.download(1, 0x1A00, 2, &w(0x6061_0008)).unwrap();
    // Mappable entries, but not the layout the node encodes: refused.
    assert_eq!(r.download(1, 0x1A00, 0, &[4]), Err(AbortCode::INCOMPATIBLE));
    assert_eq!(r.download(1, 0x1A01, 0, &[1]), Err(AbortCode::NO_OBJECT));
    for (k, e) in od::DRIVE_TPDO1.iter().enumerate() {
        r.download(1, 0x1A00, k as u8 + 1, &w(*e)).unwrap();
    }
    r.download(1, 0x1A00, 0, &[4]).unwrap();
    // TPDO1 invalid: operational, SYNC, no TPDO of joint 0 (joint 1 answers).
    r.nmt(NmtCommand::Start, 0);
    r.expect(|m| {
        matches!(
            m,
            Message::Heartbeat {
                node: Node::Joint(0),
                state: NmtState::Operational
            }
        )
        .then_some(())
    });
    r.counter += 1;
    let c = r.counter;
    r.send(Message::Sync(Some(c)));
    r.expect(|m| match m {
        Message::Tpdo { joint: 0, .. } => panic!("TPDO1 of node 1 is invalid but was sent"),
        Message::Tpdo { joint: 1, .. } => Some(()),
        _ => None,
    });
    // In operational the mapping is not writable.
    assert_eq!(r.download(1, 0x1A00, 0, &[0]), Err(AbortCode::DEVICE_STATE));
    // Valid again: TPDOs come back.
    r.download(1, 0x1800, 1, &w(0x181)).unwrap();
    r.sync(0, true);
    // Transmission type 2: every second SYNC.
    r.download(2, 0x1800, 2, &[2]).unwrap();
    assert_eq!(
        r.download(2, 0x1800, 2, &[0]),
        Err(AbortCode::INVALID_VALUE)
    );
}

#[test]
fn nmt_effects_and_the_enable_sequence_by_sdo_and_pdo() {
    let mut r = Rig::new("nmt");
    // Commission (pre-operational) and enable with SDO alone.
    r.sync(0, false);
    assert_eq!(r.state(1), DriveState::SwitchOnDisabled);
    r.enable_by_sdo(1);
    assert_ne!(r.statusword(1) & cia402::SW_FOLLOWS_COMMAND, 0);
    // Pre-operational → abort connection option 1: fault, EMCY 0x8100.
    r.nmt(NmtCommand::EnterPreOperational, 1);
    let e = r.expect(|m| match *m {
        Message::Emcy {
            node: Node::Joint(0),
            emcy,
        } => Some(emcy.code),
        _ => None,
    });
    assert_eq!(e, emcy_code::COMMUNICATION);
    r.nmt(NmtCommand::Start, 1);
    for _ in 0..300 {
        r.send(Message::Rpdo {
            joint: 0,
            pdo: JointRpdo {
                controlword: 0x0F,
                target_position: 0.1,
                ..Default::default()
            },
        });
        r.sync(0, true);
    }
    assert_eq!(
        r.state(1),
        DriveState::Fault,
        "start must not resume operation enabled"
    );
    // Fault reset and the enable sequence with PDOs alone; then drive 1 mm.
    for cw in [0x80u16, 0x06, 0x07, 0x0F] {
        r.send(Message::Rpdo {
            joint: 0,
            pdo: JointRpdo {
                controlword: cw,
                target_position: 0.1,
                ..Default::default()
            },
        });
        r.sync(0, true);
    }
    let mut sw = 0;
    for k in 1..=100 {
        let t = 0.1 + 1e-5 * f64::from(k);
        r.send(Message::Rpdo {
            joint: 0,
            pdo: JointRpdo {
                controlword: 0x0F,
                target_position: t,
                ..Default::default()
            },
        });
        sw = r.sync(0, true).unwrap();
    }
    assert_eq!(
        cia402::state_from_statusword(sw),
        Some(DriveState::OperationEnabled)
    );
    assert_ne!(sw & cia402::SW_FOLLOWS_COMMAND, 0);
    let p = r.u32_of(1, 0x6064, 0) as i32;
    // Following a 10 mm/s ramp to 0.101 m: the loop's lag 2ζv/ω ≈ 0.13 mm.
    assert!((100_700..=101_000).contains(&p), "{p}");
    // Stop with option 3 (quick stop): the drive ends in switch on disabled.
    r.download(1, 0x6007, 0, &3i16.to_le_bytes()).unwrap();
    r.nmt(NmtCommand::Stop, 1);
    r.expect(|m| {
        matches!(
            m,
            Message::Heartbeat {
                node: Node::Joint(0),
                state: NmtState::Stopped
            }
        )
        .then_some(())
    });
    // Stopped: no SDO answer, no TPDO; SYNCs step the ramp.
    for _ in 0..5 {
        r.counter = r.counter % 240 + 1;
        let c = r.counter;
        r.send(Message::Sync(Some(c)));
    }
    r.nmt(NmtCommand::EnterPreOperational, 1);
    assert_eq!(r.state(1), DriveState::SwitchOnDisabled);
    // Option 2 (disable voltage) from operation enabled, by pre-operational.
    r.enable_by_sdo(1);
    r.download(1, 0x6007, 0, &2i16.to_le_bytes()).unwrap();
    r.nmt(NmtCommand::Start, 1);
    r.nmt(NmtCommand::EnterPreOperational, 1);
    assert_eq!(r.state(1), DriveState::SwitchOnDisabled);
    // Option 0: no action, the drive stays enabled.
    r.enable_by_sdo(1);
    r.download(1, 0x6007, 0, &0i16.to_le_bytes()).unwrap();
    r.nmt(NmtCommand::Start, 1);
    r.nmt(NmtCommand::EnterPreOperational, 1);
    assert_eq!(r.state(1), DriveState::OperationEnabled);
    // Reset communication: boot-up, comm objects to defaults, 0x6007 kept.
    r.download(1, 0x1017, 0, &500u16.to_le_bytes()).unwrap();
    r.nmt(NmtCommand::ResetCommunication, 1);
    r.expect(|m| {
        matches!(
            m,
            Message::Heartbeat {
                node: Node::Joint(0),
                state: NmtState::BootUp
            }
        )
        .then_some(())
    });
    assert_eq!(r.u32_of(1, 0x1017, 0), 100);
    assert_eq!(r.u32_of(1, 0x6007, 0), 0);
    // Reset node: boot-up, the drive's power-on state, every object default.
    r.download(1, 0x607F, 0, &500_000u32.to_le_bytes()).unwrap();
    r.nmt(NmtCommand::ResetNode, 0);
    for id in [1u8, 2, 0x10] {
        r.expect(|m| {
            matches!(m, Message::Heartbeat { node, state: NmtState::BootUp } if node.id() == id)
                .then_some(())
        });
    }
    r.sync(0, false);
    assert_eq!(r.state(1), DriveState::SwitchOnDisabled);
    assert_eq!(r.u32_of(1, 0x6007, 0), 1);
    assert_eq!(r.u32_of(1, 0x607F, 0), 2_000_000);
    assert_eq!(r.u32_of(1, 0x6040, 0), 0);
    // Re-enable after the reset.
    r.enable_by_sdo(1);
}

#[test]
fn offsets_beyond_their_limits_fault_with_emcy_and_never_move() {
    let mut r = Rig::new("offset");
    r.nmt(NmtCommand::Start, 0);
    for cw in [0x00u16, 0x06, 0x07, 0x0F] {
        r.send(Message::Rpdo {
            joint: 1,
            pdo: JointRpdo {
                controlword: cw,
                target_position: 0.2,
                ..Default::default()
            },
        });
        r.sync(1, true);
    }
    assert_eq!(r.state(2), DriveState::OperationEnabled);
    // The frame: velocity offset 0x80000000.
    let mut d = [0u8; 12];
    d[0..2].copy_from_slice(&0x0Fu16.to_le_bytes());
    d[2..6].copy_from_slice(&200_000i32.to_le_bytes());
    d[6..10].copy_from_slice(&i32::MIN.to_le_bytes());
    r.raw(0x202, &d);
    r.counter += 1;
    let c = r.counter;
    r.send(Message::Sync(Some(c)));
    let e = r.expect(|m| match *m {
        Message::Emcy {
            node: Node::Joint(1),
            emcy,
        } => Some(emcy.code),
        _ => None,
    });
    assert_eq!(e, emcy_code::VELOCITY_LIMIT);
    for _ in 0..50 {
        r.sync(1, true);
    }
    assert_eq!(r.state(2), DriveState::Fault);
    assert_eq!(r.u32_of(2, 0x6064, 0) as i32, 200_000, "the drive moved");
    assert_eq!(r.u32_of(2, 0x603F, 0), u32::from(emcy_code::VELOCITY_LIMIT));
}

#[test]
fn losing_the_masters_heartbeat_aborts_the_connection() {
    let mut r = Rig::new("hb");
    r.nmt(NmtCommand::Start, 0);
    for cw in [0x00u16, 0x06, 0x07, 0x0F] {
        r.send(Message::Rpdo {
            joint: 0,
            pdo: JointRpdo {
                controlword: cw,
                target_position: 0.1,
                ..Default::default()
            },
        });
        r.sync(0, true);
    }
    // Consumer: node 0x7F, 50 ms; armed by the first heartbeat.
    r.download(1, 0x1016, 1, &((0x7Fu32 << 16) | 50).to_le_bytes())
        .unwrap();
    r.send(Message::OtherHeartbeat {
        id: 0x7F,
        state: NmtState::Operational,
    });
    let e = r.expect(|m| match *m {
        Message::Emcy {
            node: Node::Joint(0),
            emcy,
        } => Some(emcy.code),
        _ => None,
    });
    assert_eq!(e, emcy_code::HEARTBEAT);
    r.sync(0, true);
    r.sync(0, true);
    assert_eq!(r.state(1), DriveState::Fault);
}

#[test]
fn the_kernel_side_commissions_over_sdo_and_names_what_differs() {
    use crate::bus::joint_bus::{CanJointBus, CommissionProblem, JointBusConfig, JointBusError};
    let mut r = Rig::new("commission");
    let cfg = JointBusConfig {
        joints: 2,
        producer_heartbeat: Duration::from_millis(50),
        commission_ft: true,
        ..JointBusConfig::default()
    };
    // As shipped: commissioning passes, 0x1017 is written, the drives enable.
    let mut bus = CanJointBus::new(ShmPort::open(&r.name).unwrap(), cfg).unwrap();
    bus.start().unwrap();
    r.flush();
    assert_eq!(r.u32_of(1, 0x1017, 0), 50);
    assert_eq!(r.u32_of(2, 0x1017, 0), 50);
    assert_eq!(r.u32_of(0x10, 0x1017, 0), 50);
    assert_eq!(r.state(2), DriveState::OperationEnabled);
    // A device that differs: node 2's TPDO1 made invalid (pre-operational).
    r.nmt(NmtCommand::EnterPreOperational, 0);
    r.download(2, 0x1800, 1, &0x8000_0182u32.to_le_bytes())
        .unwrap();
    let mut bus = CanJointBus::new(ShmPort::open(&r.name).unwrap(), cfg).unwrap();
    let e = bus.start().unwrap_err();
    match e {
        JointBusError::Commissioning {
            node: 2,
            index: 0x1800,
            sub: 1,
            problem:
                CommissionProblem::Differs {
                    expected: 0x182,
                    got: 0x8000_0182,
                },
        } => {}
        other => panic!("{other:?}"),
    }
    assert_eq!(
        e.to_string(),
        "commissioning node 2 (joint 1), object 0x1800:01: expected 0x00000182, the device has 0x80000182"
    );
}
