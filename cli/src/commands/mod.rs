//! One file per `tandem` command: each holds the command's arguments
//! (`…Args`, clap) and its `run`. The options every host process shares
//! ([`IpcArgs`]) are here.

pub mod assist_plan;
pub mod bus_load;
pub mod contact_plan;
pub mod demos;
pub mod host_link;
pub mod inject_faults;
pub mod ipc_bench;
pub mod jitter;
pub mod kernel;
pub mod planner;
pub mod plant;
pub mod record;
pub mod replay;
pub mod run;
pub mod sim_link;
pub mod telemetry;
pub mod truth_sim;
pub mod vision;
pub mod vision_video;

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use tandem_hostio::link::config::default_instance;
use tandem_hostio::link::IpcConfig;

/// Options every host process shares.
#[derive(Debug, Clone, Args)]
pub struct IpcArgs {
    /// Instance name: services are `tandem/<instance>/…` [env: TANDEM_INSTANCE, default "default"].
    #[arg(long)]
    pub instance: Option<String>,
    /// An iceoryx2 config file to use instead of the built-in configuration [env: TANDEM_IOX2_CONFIG].
    #[arg(long)]
    pub iox2_config: Option<PathBuf>,
}

impl IpcArgs {
    /// The IPC configuration these options select.
    pub fn config(&self) -> Result<IpcConfig> {
        let instance = self.instance.clone().unwrap_or_else(default_instance);
        match &self.iox2_config {
            Some(p) => IpcConfig::from_file(&instance, p),
            None => IpcConfig::new(&instance),
        }
    }
}
