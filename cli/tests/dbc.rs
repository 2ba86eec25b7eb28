//! `bus/tandem.dbc` against the Rust codec, through cantools (PyPI) in the
//! repository's `.venv` (feature `python-tests`; `cargo xtask test` creates
//! the venv and runs this target).

mod bus_common;

use bus_common::*;
use rand::{Rng, SeedableRng};
use tandem_canopen::cia402::statusword_for_state;
use tandem_canopen::sdo::SDO_LEN;
use tandem_canopen::*;
use tandem_hal::{DriveState, Wrench};

fn samples() -> Vec<Message> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut v = vec![
        Message::Nmt {
            command: NmtCommand::Start,
            node: 0,
        },
        Message::Nmt {
            command: NmtCommand::ResetCommunication,
            node: FT_NODE_ID,
        },
        Message::Sync(Some(1)),
        Message::Sync(Some(240)),
        Message::SdoRequest {
            node: 1,
            data: [0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0],
        },
        Message::SdoResponse {
            node: 4,
            data: [0x4B, 0x41, 0x60, 0x00, 0x37, 0x16, 0, 0],
        },
        Message::SdoResponse {
            node: FT_NODE_ID,
            data: [0x80, 0x00, 0x30, 0x00, 0x00, 0x00, 0x02, 0x06],
        },
        Message::OtherHeartbeat {
            id: 0x7F,
            state: NmtState::Operational,
        },
        Message::Heartbeat {
            node: Node::ForceTorque,
            state: NmtState::Operational,
        },
        Message::Emcy {
            node: Node::Joint(3),
            emcy: Emergency {
                code: emcy_code::FOLLOWING_ERROR,
                register: 0x81,
                manufacturer: [1, 2, 3, 4, 0xFF],
            },
        },
        Message::Emcy {
            node: Node::ForceTorque,
            emcy: Emergency {
                code: 0x5000,
                register: 1,
                manufacturer: [0; 5],
            },
        },
    ];
    let states = [
        DriveState::SwitchOnDisabled,
        DriveState::OperationEnabled,
        DriveState::Fault,
        DriveState::QuickStopActive,
    ];
    for i in 0..200 {
        let joint = (i % 8) as u8;
        v.push(Message::Rpdo {
            joint,
            pdo: JointRpdo {
                controlword: rng.random(),
                target_position: rng.random_range(-2147.0..2147.0),
                velocity_offset: rng.random_range(-2147.0..2147.0),
                torque_offset: rng.random_range(-3276.0..3276.0),
            },
        });
        v.push(Message::Tpdo {
            joint,
            pdo: JointTpdo {
                statusword: statusword_for_state(states[i % 4]) | 0x0210,
                position: rng.random_range(-2147.0..2147.0),
                velocity: rng.random_range(-83.8..83.8),
                effort: rng.random_range(-83886.0..83886.0),
            },
        });
        v.push(Message::Heartbeat {
            node: Node::Joint(joint),
            state: NmtState::PreOperational,
        });
        let f: [f64; 3] = std::array::from_fn(|_| rng.random_range(-8388.0..8388.0));
        let t: [f64; 3] = std::array::from_fn(|_| rng.random_range(-838.0..838.0));
        v.push(Message::Wrench(WrenchTpdo {
            wrench: Wrench {
                force: f,
                torque: t,
            },
            status: (i % 2) as u8,
            counter: i as u8,
        }));
    }
    // Extremes of every field.
    v.push(Message::Tpdo {
        joint: 7,
        pdo: JointTpdo {
            statusword: 0xFFF7 & !0x40,
            position: -2147.483648,
            velocity: -83.88608,
            effort: 83886.07,
        },
    });
    v.push(Message::Rpdo {
        joint: 0,
        pdo: JointRpdo {
            controlword: 0xFFFF,
            target_position: 2147.483647,
            velocity_offset: -2147.483648,
            torque_offset: -3276.8,
        },
    });
    v
}

#[test]
fn dbc_lists_every_frame_of_the_mapping_with_its_format() {
    let msgs = dbc_tool(&["check", &dbc_path()], "");
    let find = |id: u64| {
        msgs.iter()
            .find(|m| m["id"].as_u64() == Some(id))
            .unwrap_or_else(|| panic!("COB-ID {id:#x} not in the DBC"))
    };
    let mut expected = vec![
        (0x000, 2, false),
        (0x080, 1, false),
        (0x190, WRENCH_LEN, true),
        (0x090, EMCY_LEN, false),
        (0x710, 1, false),
        // The master's heartbeat (node 0x7F) and the F/T node's default SDO.
        (0x77F, 1, false),
        (0x600 + 0x10, SDO_LEN, false),
        (0x580 + 0x10, SDO_LEN, false),
    ];
    for n in 1..=MAX_JOINTS as u64 {
        expected.extend([(0x600 + n, SDO_LEN, false), (0x580 + n, SDO_LEN, false)]);
        expected.extend([
            (0x200 + n, RPDO_LEN, true),
            (0x180 + n, TPDO_LEN, true),
            (0x080 + n, EMCY_LEN, false),
            (0x700 + n, 1, false),
        ]);
    }
    for (id, len, fd) in &expected {
        let m = find(*id);
        assert_eq!(m["len"].as_u64(), Some(*len as u64), "{m}");
        assert_eq!(m["fd"].as_bool(), Some(*fd), "{m}");
    }
    assert_eq!(
        msgs.len(),
        expected.len(),
        "the DBC has frames the codec does not know"
    );
    // Units and scales of the scaled signals.
    let tpdo = find(0x181);
    assert_eq!(tpdo["signals"]["ActualPosition"]["unit"], "m");
    assert_eq!(
        tpdo["signals"]["ActualVelocity"]["scale"].as_f64(),
        Some(VELOCITY_SCALE)
    );
    assert_eq!(
        tpdo["signals"]["ActualEffort"]["scale"].as_f64(),
        Some(EFFORT_SCALE)
    );
    let ft = find(0x190);
    assert_eq!(ft["signals"]["ForceZ"]["scale"].as_f64(), Some(FORCE_SCALE));
    assert_eq!(ft["signals"]["TorqueZ"]["unit"], "N.m");
}

#[test]
fn cantools_decodes_rust_frames_to_the_same_values() {
    let msgs = samples();
    let mut input = String::new();
    let mut decoded = vec![];
    for m in &msgs {
        let e = m.encode().unwrap();
        input.push_str(&format!(
            "{:03x} {}\n",
            e.cob_id,
            e.payload()
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect::<String>()
        ));
        // Compare with what Rust itself decodes from these bytes (the quantised values).
        let f: BusFrame = e.to_frame().unwrap();
        decoded.push(decode(&f).unwrap());
    }
    let out = dbc_tool(&["decode", &dbc_path()], &input);
    assert_eq!(out.len(), msgs.len());
    for (py, m) in out.iter().zip(&decoded) {
        let (name, sigs) = signals_of(m);
        assert_eq!(py["name"].as_str(), Some(name.as_str()));
        assert_eq!(py["signals"].as_object().unwrap().len(), sigs.len(), "{py}");
        for (s, v) in sigs {
            let p = py["signals"][s]
                .as_f64()
                .unwrap_or_else(|| panic!("{name}.{s} missing in {py}"));
            assert!(close(p, v), "{name}.{s}: cantools {p}, Rust {v}");
        }
    }
}

#[test]
fn cantools_encodes_to_the_same_bytes_as_rust() {
    let msgs: Vec<Message> = samples()
        .into_iter()
        .map(|m| decode::<BusFrame>(&m.to_frame().unwrap()).unwrap())
        .collect();
    let mut input = String::new();
    for m in &msgs {
        let (name, sigs) = signals_of(m);
        let obj: serde_json::Map<String, serde_json::Value> = sigs
            .iter()
            .map(|(k, v)| (k.to_string(), serde_json::json!(v)))
            .collect();
        input.push_str(&serde_json::json!({"name": name, "signals": obj}).to_string());
        input.push('\n');
    }
    let out = dbc_tool(&["encode", &dbc_path()], &input);
    assert_eq!(out.len(), msgs.len());
    for (py, m) in out.iter().zip(&msgs) {
        let e = m.encode().unwrap();
        let hex: String = e.payload().iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(py["id"].as_u64(), Some(e.cob_id as u64));
        assert_eq!(py["data"].as_str(), Some(hex.as_str()), "{m:?}");
    }
}
