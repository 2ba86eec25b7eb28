use super::*;
use embedded_can::ExtendedId;
use proptest::prelude::*;
use tandem_hal::joint::DriveState;

fn round_trip(m: Message) -> Message {
    let f: BusFrame = m.to_frame().unwrap();
    assert_eq!(f.is_fd(), m.encode().unwrap().fd);
    decode(&f).unwrap()
}

#[test]
fn fixed_messages_round_trip() {
    let msgs = [
        Message::Nmt {
            command: NmtCommand::Start,
            node: 0,
        },
        Message::Nmt {
            command: NmtCommand::ResetNode,
            node: 3,
        },
        Message::Sync(None),
        Message::Sync(Some(17)),
        Message::Heartbeat {
            node: Node::Joint(2),
            state: NmtState::Operational,
        },
        Message::Heartbeat {
            node: Node::ForceTorque,
            state: NmtState::PreOperational,
        },
        Message::Emcy {
            node: Node::Joint(0),
            emcy: Emergency {
                code: emcy_code::FOLLOWING_ERROR,
                register: 0x81,
                manufacturer: [1, 2, 3, 4, 5],
            },
        },
    ];
    for m in msgs {
        assert_eq!(round_trip(m), m);
    }
}

#[test]
fn known_bytes() {
    // Hand-encoded: RPDO1 of joint 1 (node 2, COB 0x202): controlword 0x000F,
    // target 0.25 m = 250000 counts = 0x0003D090, velocity offset -0.5 m/s =
    // -500000 = 0xFFF85EE0, torque offset 1.5 N = 15 = 0x000F.
    let m = Message::Rpdo {
        joint: 1,
        pdo: JointRpdo {
            controlword: 0x0F,
            target_position: 0.25,
            velocity_offset: -0.5,
            torque_offset: 1.5,
        },
    };
    let e = m.encode().unwrap();
    assert_eq!(e.cob_id, 0x202);
    assert!(e.fd);
    assert_eq!(
        e.payload(),
        &[0x0F, 0x00, 0x90, 0xD0, 0x03, 0x00, 0xE0, 0x5E, 0xF8, 0xFF, 0x0F, 0x00]
    );
    // TPDO1 of joint 3 (COB 0x184): statusword 0x0237, position -1e-6 m,
    // velocity -1e-5 m/s (i24 0xFFFFFF), effort 83886.07 N (i24 max 0x7FFFFF).
    let m = Message::Tpdo {
        joint: 3,
        pdo: JointTpdo {
            statusword: 0x0237,
            position: -1e-6,
            velocity: -1e-5,
            effort: 83886.07,
        },
    };
    let e = m.encode().unwrap();
    assert_eq!(e.cob_id, 0x184);
    assert_eq!(
        e.payload(),
        &[0x37, 0x02, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x7F]
    );
    let e = Message::Heartbeat {
        node: Node::ForceTorque,
        state: NmtState::Operational,
    }
    .encode()
    .unwrap();
    assert_eq!((e.cob_id, e.payload()), (0x710, &[5u8][..]));
    let e = Message::Nmt {
        command: NmtCommand::Start,
        node: 0,
    }
    .encode()
    .unwrap();
    assert_eq!((e.cob_id, e.payload()), (0x000, &[1u8, 0][..]));
}

#[test]
fn statusword_decodes_to_drive_state() {
    let f = BusFrame::standard(0x181, &[0x18, 0x02, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]).unwrap();
    match decode(&f).unwrap() {
        Message::Tpdo { joint: 0, pdo } => assert_eq!(pdo.state(), Some(DriveState::Fault)),
        other => panic!("{other:?}"),
    }
}

#[test]
fn sdo_frames_and_other_heartbeats() {
    let req = [0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0];
    let f = BusFrame::standard(0x601, &req).unwrap();
    assert_eq!(decode(&f), Ok(Message::SdoRequest { node: 1, data: req }));
    assert_eq!(
        round_trip(Message::SdoRequest { node: 1, data: req }),
        Message::SdoRequest { node: 1, data: req }
    );
    let f = BusFrame::standard(0x5FF, &req).unwrap();
    assert_eq!(
        decode(&f),
        Ok(Message::SdoResponse {
            node: 0x7F,
            data: req
        })
    );
    // SDO frames are classic and 8 bytes.
    let f = BusFrame::standard(0x601, &[0x40, 0x41, 0x60]).unwrap();
    assert_eq!(
        decode(&f),
        Err(DecodeError::WrongLength {
            cob_id: 0x601,
            expected: 8,
            got: 3
        })
    );
    let f = BusFrame::standard(0x601, &[0u8; 12]).unwrap();
    assert_eq!(decode(&f), Err(DecodeError::FdWhereClassic(0x601)));
    // A master's heartbeat (node 0x7F), and one with an unknown state.
    let f = BusFrame::standard(0x77F, &[0x05]).unwrap();
    assert_eq!(
        decode(&f),
        Ok(Message::OtherHeartbeat {
            id: 0x7F,
            state: NmtState::Operational
        })
    );
    let f = BusFrame::standard(0x77F, &[0x06]).unwrap();
    assert_eq!(
        decode(&f),
        Err(DecodeError::OutOfRange {
            cob_id: 0x77F,
            signal: "nmt_state"
        })
    );
    assert!(Message::SdoRequest { node: 0, data: req }.encode().is_err());
    assert!(Message::OtherHeartbeat {
        id: 128,
        state: NmtState::Stopped
    }
    .encode()
    .is_err());
}

#[test]
fn bad_frames_are_typed_errors() {
    let pdo12 = [0u8; 12];
    // Unknown COB-IDs: TPDO2 of node 1, node 9 (not mapped), RPDO1 of the F/T node,
    // the SDO of node id 0.
    for id in [0x281, 0x189, 0x210, 0x600, 0x580, 0x7FF] {
        let f = BusFrame::standard(id, &[0; 8]).unwrap();
        assert_eq!(decode(&f), Err(DecodeError::UnknownCobId(id)), "{id:#x}");
    }
    let ext = BusFrame::new(ExtendedId::new(0x181).unwrap(), &pdo12).unwrap();
    assert_eq!(decode(&ext), Err(DecodeError::ExtendedId));
    let rtr = BusFrame::new_remote(StandardId::new(0x701).unwrap(), 1).unwrap();
    assert_eq!(decode(&rtr), Err(DecodeError::RemoteFrame));
    // Wrong DLC.
    let f = BusFrame::standard(0x701, &[5, 0]).unwrap();
    assert_eq!(
        decode(&f),
        Err(DecodeError::WrongLength {
            cob_id: 0x701,
            expected: 1,
            got: 2
        })
    );
    let f = BusFrame::standard(0x181, &[0; 16]).unwrap();
    assert_eq!(
        decode(&f),
        Err(DecodeError::WrongLength {
            cob_id: 0x181,
            expected: 12,
            got: 16
        })
    );
    // FD where classic expected (an 8-byte FD EMCY, a 12-byte "EMCY"), classic where FD expected.
    let f = BusFrame::fd(StandardId::new(0x081).unwrap(), &[0; 8]).unwrap();
    assert_eq!(
        decode_parts(f.id(), false, f.is_fd(), f.data()),
        Err(DecodeError::FdWhereClassic(0x081))
    );
    let f = BusFrame::standard(0x081, &pdo12).unwrap();
    assert_eq!(decode(&f), Err(DecodeError::FdWhereClassic(0x081)));
    let f = BusFrame::standard(0x181, &[0x37, 0x02, 0, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(decode(&f), Err(DecodeError::ClassicWhereFd(0x181)));
    // Out of range: unknown heartbeat state, unknown NMT command, statusword matching no state, F/T reserved bits.
    let f = BusFrame::standard(0x701, &[3]).unwrap();
    assert_eq!(
        decode(&f),
        Err(DecodeError::OutOfRange {
            cob_id: 0x701,
            signal: "nmt_state"
        })
    );
    let f = BusFrame::standard(0x000, &[0x55, 0]).unwrap();
    assert_eq!(
        decode(&f),
        Err(DecodeError::OutOfRange {
            cob_id: 0,
            signal: "nmt_command"
        })
    );
    let mut sw = pdo12;
    sw[0] = 0x01;
    let f = BusFrame::standard(0x181, &sw).unwrap();
    assert_eq!(
        decode(&f),
        Err(DecodeError::OutOfRange {
            cob_id: 0x181,
            signal: "statusword"
        })
    );
    let mut ft = [0u8; 20];
    ft[18] = 0x02;
    let f = BusFrame::standard(0x190, &ft).unwrap();
    assert_eq!(
        decode(&f),
        Err(DecodeError::OutOfRange {
            cob_id: 0x190,
            signal: "ft_status"
        })
    );
}

#[test]
fn encode_rejects_bad_values() {
    let bad = [
        Message::Rpdo {
            joint: 0,
            pdo: JointRpdo {
                target_position: f64::NAN,
                ..Default::default()
            },
        },
        Message::Rpdo {
            joint: 0,
            pdo: JointRpdo {
                target_position: 2200.0,
                ..Default::default()
            },
        },
        Message::Rpdo {
            joint: 0,
            pdo: JointRpdo {
                torque_offset: 4000.0,
                ..Default::default()
            },
        },
        Message::Tpdo {
            joint: 0,
            pdo: JointTpdo {
                statusword: 0x0237,
                velocity: 84.0,
                ..Default::default()
            },
        },
        Message::Tpdo {
            joint: 0,
            pdo: JointTpdo {
                statusword: 0x0001,
                ..Default::default()
            },
        },
        Message::Wrench(WrenchTpdo {
            wrench: Wrench::from_array([0.0, 0.0, 9000.0, 0.0, 0.0, 0.0]),
            ..Default::default()
        }),
        Message::Wrench(WrenchTpdo {
            wrench: Wrench::from_array([0.0, 0.0, 0.0, f64::INFINITY, 0.0, 0.0]),
            ..Default::default()
        }),
    ];
    for m in bad {
        assert!(
            matches!(m.encode(), Err(EncodeError::OutOfRange(_))),
            "{m:?}"
        );
    }
    assert_eq!(
        Message::Rpdo {
            joint: 8,
            pdo: JointRpdo::default()
        }
        .encode(),
        Err(EncodeError::BadNode)
    );
}

const STATUSWORDS: [u16; 8] = [
    0x0000, 0x0250, 0x0231, 0x0233, 0x0237, 0x0217, 0x021F, 0x0218,
];

proptest! {
    #[test]
    fn joint_pdos_round_trip_within_half_a_count(
        joint in 0u8..8, cw in any::<u16>(), sw in 0usize..8,
        p in -2000.0f64..2000.0, v in -80.0f64..80.0, e in -80000.0f64..80000.0,
        vo in -2000.0f64..2000.0, to in -3000.0f64..3000.0,
    ) {
        let r = round_trip(Message::Rpdo { joint, pdo: JointRpdo { controlword: cw, target_position: p, velocity_offset: vo, torque_offset: to } });
        let Message::Rpdo { joint: j, pdo } = r else { panic!("{r:?}") };
        prop_assert_eq!(j, joint);
        prop_assert_eq!(pdo.controlword, cw);
        prop_assert!((pdo.target_position - p).abs() <= POSITION_SCALE / 2.0 + 1e-12);
        prop_assert!((pdo.velocity_offset - vo).abs() <= VELOCITY_OFFSET_SCALE / 2.0 + 1e-12);
        prop_assert!((pdo.torque_offset - to).abs() <= TORQUE_OFFSET_SCALE / 2.0 + 1e-9);
        let statusword = STATUSWORDS[sw];
        let r = round_trip(Message::Tpdo { joint, pdo: JointTpdo { statusword, position: p, velocity: v, effort: e } });
        let Message::Tpdo { joint: j, pdo } = r else { panic!("{r:?}") };
        prop_assert_eq!(j, joint);
        prop_assert_eq!(pdo.statusword, statusword);
        prop_assert!((pdo.position - p).abs() <= POSITION_SCALE / 2.0 + 1e-12);
        prop_assert!((pdo.velocity - v).abs() <= VELOCITY_SCALE / 2.0 + 1e-12);
        prop_assert!((pdo.effort - e).abs() <= EFFORT_SCALE / 2.0 + 1e-9);
    }

    #[test]
    fn wrench_round_trips(f in prop::array::uniform3(-8000.0f64..8000.0), t in prop::array::uniform3(-800.0f64..800.0), fault in any::<bool>(), counter in any::<u8>()) {
        let w = WrenchTpdo { wrench: Wrench { force: f, torque: t }, status: u8::from(fault), counter };
        let Message::Wrench(d) = round_trip(Message::Wrench(w)) else { panic!() };
        prop_assert_eq!((d.status, d.counter), (w.status, w.counter));
        for i in 0..3 {
            prop_assert!((d.wrench.force[i] - f[i]).abs() <= FORCE_SCALE / 2.0 + 1e-9);
            prop_assert!((d.wrench.torque[i] - t[i]).abs() <= TORQUE_SCALE / 2.0 + 1e-9);
        }
    }

    #[test]
    fn decoded_frames_re_encode_to_the_same_bytes(id in 0u16..0x800, data in prop::collection::vec(any::<u8>(), 0..=64), fd in any::<bool>()) {
        // Any frame that decodes re-encodes byte-for-byte (the codec is a bijection on valid frames).
        if let Ok(m) = decode_parts(Id::Standard(StandardId::new(id).unwrap()), false, fd, &data) {
            let e = m.encode().unwrap();
            prop_assert_eq!(e.cob_id, id);
            prop_assert_eq!(e.fd, fd);
            prop_assert_eq!(e.payload(), &data[..]);
        }
    }
}
