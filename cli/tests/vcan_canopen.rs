//! An independent CANopen master against the simulated devices on a real
//! SocketCAN interface (feature `vcan-tests`; `cargo xtask vcan-tests` runs
//! it in the VM over vcan0, or natively on a host with vcan0).
//!
//! python-canopen (the repository's `.venv`, or `TANDEM_PYTHON`) runs
//! `bus/canopen_master.py` against the real `tandem plant` process (4
//! drives + the F/T node): every NMT command with its CiA 301/402 effects,
//! every CiA 402 transition, SDO reads and writes of every object of the
//! dictionaries (expedited and segmented) and their aborts, the PDO mapping
//! procedure, malformed frames, offsets beyond their limits (EMCY and
//! fault, no motion), the heartbeat consumer, and commission → enable →
//! drive → reset → re-enable of every drive with SDO and PDO alone. The
//! script's waits are hang guards; it prints its counts as JSON.
//!
//! Needs `TANDEM_CAN_IFACE`; without it the test fails (never skipped).

mod bus_common;

use bus_common::*;
use std::process::{Command, Stdio};

fn iface() -> String {
    std::env::var("TANDEM_CAN_IFACE").unwrap_or_else(|_| {
        panic!("TANDEM_CAN_IFACE is not set: the vcan tests need a SocketCAN interface (run them through the VM harness, or set it to a vcan interface)")
    })
}

#[test]
fn vcan_python_canopen_master_commissions_drives_and_walks_nmt_sdo_and_cia402() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let iface = iface();
    let _plant = spawn_plant(&iface, &[]);
    let out = Command::new(python())
        .arg(repo_root().join("bus/canopen_master.py"))
        .args([&iface, "4"])
        .stdout(Stdio::piped())
        .output()
        .expect("spawn python-canopen master");
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("python-canopen master: {text}");
    let line = text.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(line)
        .unwrap_or_else(|e| panic!("master output is not JSON ({e}): {text}"));
    assert_eq!(
        v["ok"], true,
        "python-canopen master failed: {}",
        v["error"]
    );
    assert!(out.status.success(), "exit {:?}", out.status);
    let n = |k: &str| v["counts"][k].as_u64().unwrap_or(0);
    // Every drive re-enabled after a reset node, twice each.
    assert_eq!(n("reset_reenable"), 8);
    // Both kinds of transfer, both directions, and aborts of each kind.
    assert!(n("segmented_reads") >= 10, "{v}");
    assert!(n("segmented_writes") >= 5, "{v}");
    assert!(n("aborts") >= 100, "{v}");
    assert!(n("malformed") >= 10, "{v}");
    assert!(n("emcy") >= 4 * 8, "{v}");
}
