//! `tandem plant --session FILE`: the scenario's plant on the joint bus —
//! its object and sensor, start pose, noise seed and partner — plus what
//! only a simulation has: the partner's hands published at 200 Hz on the
//! truth channel (for `tandem vision`'s camera, which watches the hands),
//! and the true state after every SYNC written to the record.

use super::record::{PlantLine, Recorder};
use crate::bus::plant::{self, PlantOptions, PlantStats, SyncState};
use crate::bus::BusChoice;
use crate::link::{Channel, Endpoint};
use crate::nodes::IpcArgs;
use crate::scenario::Scenario;
use anyhow::Result;
use std::path::Path;
use tandem_hal::msg::PlantTruth;

/// Run the plant of `s` (overriding `opts`' partner, physics, start and seed).
pub fn run(
    bus: &BusChoice,
    mut opts: PlantOptions,
    s: &Scenario,
    ipc: &IpcArgs,
    record: Option<&Path>,
) -> Result<PlantStats> {
    s.human.validate().map_err(anyhow::Error::msg)?;
    opts.human = s.human.clone();
    opts.physics = s.plant;
    opts.initial_positions = s.plant.start.to_vec();
    opts.seed = s.seed;
    let ipc = ipc.config()?;
    let endpoint = Endpoint::open(&ipc, "tandem-plant")?;
    // After the iceoryx2 node (which installs its own handler): ours chains to it.
    opts.stop = Some(super::stop_flag()?);
    let mut truth = endpoint.sender::<PlantTruth>(Channel::Truth)?;
    let mut rec = match record {
        Some(p) => Some(Recorder::<PlantLine>::spawn(p, 1 << 16)?),
        None => None,
    };
    let decimation = ((0.005 / opts.dt).round() as u64).max(1);
    let mut seq = 0u32;
    let mut failure: Option<anyhow::Error> = None;
    let mut observe = |st: &SyncState| {
        if failure.is_some() {
            return;
        }
        let now = crate::link::monotonic_now();
        let r = (|| -> Result<()> {
            if st.sync % decimation == 1 || decimation == 1 {
                truth.send(&PlantTruth {
                    stamp: now,
                    sequence: seq,
                    reserved: 0,
                    object_pose: st.pose,
                    object_velocity: st.velocity,
                    hand_position: st.hands.0,
                    hand_velocity: st.hands.1,
                })?;
                seq = seq.wrapping_add(1);
            }
            if let Some(w) = rec.as_mut() {
                w.send(PlantLine {
                    mono_ns: now.as_nanos(),
                    sync: st.sync,
                    t: st.t,
                    pose: st.pose,
                    velocity: st.velocity,
                    human_force: st.human_force,
                    intended: st.intended,
                });
            }
            Ok(())
        })();
        if let Err(e) = r {
            failure = Some(e);
        }
    };
    let locked = crate::jitter::rt::lock_memory();
    println!("tandem plant: {}: {}", locked.name, locked.detail);
    let stats = plant::run_observed(bus, &opts, &mut observe)?;
    if let Some(e) = failure {
        return Err(e.context("the plant's truth publisher or record"));
    }
    if let Some(w) = rec {
        let dropped = w.finish()?;
        anyhow::ensure!(dropped == 0, "the record dropped {dropped} lines (its writer fell behind)");
    }
    Ok(stats)
}
