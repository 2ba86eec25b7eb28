//! The one place for tandem's iceoryx2 configuration: the iceoryx2 [`Config`]
//! every tandem process uses, the service names (all under
//! `tandem/<instance>/`), and the quality-of-service settings of each channel.
//!
//! The iceoryx2 configuration is explicit: the repository's
//! `config/iceoryx2.toml` ([`SHIPPED_CONFIG`], compiled into the binary) or a
//! file given explicitly (`--iox2-config FILE`, or `TANDEM_IOX2_CONFIG`) —
//! never one found by iceoryx2's own search, which starts at
//! `./config/iceoryx2.toml` relative to the working directory, so two
//! processes started in different folders could otherwise end up on
//! different configurations and never see each other (design §10). A file
//! given explicitly also becomes iceoryx2's global configuration
//! ([`Config::setup_global_config_from_file`]), so iceoryx2's internal
//! fallbacks use it too and never log "No config file was loaded".
//!
//! `tandem run` gives every session its own resource prefix and root folder
//! ([`IpcConfig::for_session`]) and writes them to a file its children load,
//! so that everything iceoryx2 creates for a session can be found and removed
//! when it ends ([`remove_session_resources`]), even after a child was killed.

use anyhow::{bail, Context, Result};
use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, FilePath, SemanticString, ServiceName};

/// Prefix of every iceoryx2 resource (shared-memory segment, node file) that
/// tandem creates, so that tandem never mixes with other iceoryx2 users on the
/// machine. The Python example sets the same prefix.
pub const RESOURCE_PREFIX: &str = "tandem_";

/// tandem's iceoryx2 configuration as shipped in `config/iceoryx2.toml`:
/// iceoryx2's defaults with the resource prefix [`RESOURCE_PREFIX`].
pub const SHIPPED_CONFIG: &str = include_str!("../../../config/iceoryx2.toml");

/// Root of all tandem service names.
pub const SERVICE_ROOT: &str = "tandem";

/// Environment variable naming an iceoryx2 config file to use instead of the
/// built-in one.
pub const CONFIG_ENV: &str = "TANDEM_IOX2_CONFIG";

/// Environment variable with the default instance name.
pub const INSTANCE_ENV: &str = "TANDEM_INSTANCE";

/// The channels tandem uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Vision node → kernel: [`tandem_hal::msg::VisionSummary`].
    Vision,
    /// Planner → kernel: [`tandem_hal::msg::PlannerMessage`].
    Planner,
    /// Operator / supervisor → kernel: [`tandem_hal::msg::OperatorCommand`].
    Operator,
    /// Kernel → anyone: [`tandem_hal::msg::Telemetry`].
    Telemetry,
    /// Plant simulation → simulated camera: [`tandem_hal::msg::PlantTruth`].
    Truth,
    /// Hand-over cue source (pose cues and grip force of the partner, seed
    /// 001) → kernel: [`tandem_hal::msg::HandoverCues`].
    Handover,
    /// Working memory (`tandem task`, seed 003) → kernel: the enabled
    /// behaviours in contention, [`tandem_hal::msg::BehaviourSet`].
    Behaviours,
}

impl Channel {
    /// Every channel.
    pub const ALL: [Channel; 7] = [
        Channel::Vision,
        Channel::Planner,
        Channel::Operator,
        Channel::Telemetry,
        Channel::Truth,
        Channel::Handover,
        Channel::Behaviours,
    ];

    /// The last element of the service name.
    pub const fn name(self) -> &'static str {
        match self {
            Channel::Vision => "vision",
            Channel::Planner => "planner",
            Channel::Operator => "operator",
            Channel::Telemetry => "telemetry",
            Channel::Truth => "truth",
            Channel::Handover => "handover",
            Channel::Behaviours => "behaviours",
        }
    }

    /// The quality of service of this channel.
    ///
    /// - Safe overflow is on everywhere: a full subscriber buffer loses its
    ///   oldest sample, the publisher never waits. Together with
    ///   [`iceoryx2::prelude::BackpressureStrategy::DiscardData`] on every
    ///   publisher this means no tandem publisher can block (design §10: with
    ///   safe overflow off and `RetryUntilDelivered`, a slow reader blocks the
    ///   publisher — for the kernel's telemetry that would stall the 1 kHz loop).
    /// - Vision, hand-over cues and operator have no history: a stale frame or a stale
    ///   command must not reach a kernel that starts later. The planner keeps
    ///   one sample of history so that a kernel (or host link) that starts or
    ///   restarts after the planner receives the plan in force; so does the
    ///   behaviour set (the working memory's set in force).
    /// - Buffers: the kernel drains every subscriber once per 1 ms tick, so a
    ///   few samples are plenty for 30 Hz vision and sporadic plans; telemetry
    ///   subscribers (loggers, plots) may be slower and get a deeper buffer.
    pub const fn qos(self) -> Qos {
        match self {
            Channel::Vision => Qos {
                buffer: 4,
                history: 0,
                max_publishers: 2,
                max_subscribers: 4,
                max_nodes: 8,
            },
            Channel::Planner => Qos {
                buffer: 4,
                history: 1,
                max_publishers: 2,
                max_subscribers: 4,
                max_nodes: 8,
            },
            Channel::Operator => Qos {
                buffer: 8,
                history: 0,
                max_publishers: 4,
                max_subscribers: 4,
                max_nodes: 8,
            },
            Channel::Telemetry => Qos {
                buffer: 256,
                history: 0,
                max_publishers: 1,
                max_subscribers: 8,
                max_nodes: 12,
            },
            Channel::Truth => Qos {
                buffer: 8,
                history: 0,
                max_publishers: 1,
                max_subscribers: 4,
                max_nodes: 8,
            },
            Channel::Handover => Qos {
                buffer: 4,
                history: 0,
                max_publishers: 2,
                max_subscribers: 4,
                max_nodes: 8,
            },
            Channel::Behaviours => Qos {
                buffer: 4,
                history: 1,
                max_publishers: 2,
                max_subscribers: 4,
                max_nodes: 8,
            },
        }
    }
}

/// Quality-of-service settings of one publish-subscribe service. Safe
/// overflow is always on and is not a setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Subscriber buffer size (samples).
    pub buffer: usize,
    /// History delivered to late subscribers (samples).
    pub history: usize,
    /// Maximum simultaneous publishers (a restarted node needs the slot of its
    /// dead predecessor until that is cleaned up, hence ≥ 2 for the nodes).
    pub max_publishers: usize,
    /// Maximum simultaneous subscribers.
    pub max_subscribers: usize,
    /// Maximum nodes attached to the service.
    pub max_nodes: usize,
}

/// Where a tandem process finds its peers: an instance name (so that several
/// tandem systems, or parallel tests, share a machine without interfering)
/// and the iceoryx2 configuration.
#[derive(Debug, Clone)]
pub struct IpcConfig {
    instance: String,
    iceoryx: Config,
}

impl IpcConfig {
    /// The built-in configuration for `instance` ([`SHIPPED_CONFIG`]). If
    /// [`CONFIG_ENV`] is set, that file is loaded instead.
    pub fn new(instance: &str) -> Result<Self> {
        match std::env::var_os(CONFIG_ENV) {
            Some(path) => Self::from_file(instance, std::path::Path::new(&path)),
            None => Self::with_iceoryx(instance, Self::builtin_iceoryx()?),
        }
    }

    /// Load the iceoryx2 configuration from an explicit file.
    pub fn from_file(instance: &str, path: &std::path::Path) -> Result<Self> {
        let text = path.to_str().context("iceoryx2 config path is not UTF-8")?;
        let fp = FilePath::new(text.as_bytes())
            .map_err(|e| anyhow::anyhow!("iceoryx2 config path {text:?}: {e:?}"))?;
        let cfg = Config::from_file(&fp)
            .map_err(|e| anyhow::anyhow!("iceoryx2 config file {text:?}: {e:?}"))?;
        // The same file as iceoryx2's global configuration (the first file
        // wins; the call fails only if the file could not be read, which
        // `from_file` just did).
        let _ = Config::setup_global_config_from_file(&fp);
        Self::with_iceoryx(instance, cfg)
    }

    /// Use a given iceoryx2 configuration.
    pub fn with_iceoryx(instance: &str, iceoryx: Config) -> Result<Self> {
        validate_instance(instance)?;
        Ok(IpcConfig {
            instance: instance.to_owned(),
            iceoryx,
        })
    }

    /// The shipped configuration ([`SHIPPED_CONFIG`]).
    pub fn builtin_iceoryx() -> Result<Config> {
        toml::from_str(SHIPPED_CONFIG).context("the shipped config/iceoryx2.toml")
    }

    /// The configuration of one `tandem run` session `instance`: this
    /// configuration with the resource prefix [`session_prefix`] and the
    /// root folder [`session_root`], so that nothing of the session mixes
    /// with other tandem processes and all of it can be removed at its end.
    pub fn for_session(&self, instance: &str) -> Result<Self> {
        validate_instance(instance)?;
        let mut cfg = self.iceoryx.clone();
        let prefix = session_prefix(instance);
        cfg.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|e| anyhow::anyhow!("prefix {prefix:?}: {e:?}"))?;
        let root = session_root(&self.iceoryx, instance);
        let root = format!("{}/", root.display());
        cfg.global.set_root_path(
            &iceoryx2::prelude::Path::new(root.as_bytes())
                .map_err(|e| anyhow::anyhow!("root path {root:?}: {e:?}"))?,
        );
        Self::with_iceoryx(instance, cfg)
    }

    /// Write this iceoryx2 configuration as a TOML file (that
    /// [`IpcConfig::from_file`] loads).
    pub fn write_file(&self, path: &std::path::Path) -> Result<()> {
        let text = toml::to_string(&self.iceoryx).context("serialising the iceoryx2 config")?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
    }

    /// The instance name.
    pub fn instance(&self) -> &str {
        &self.instance
    }

    /// The iceoryx2 configuration.
    pub fn iceoryx(&self) -> &Config {
        &self.iceoryx
    }

    /// The service name string of a channel: `tandem/<instance>/<channel>`.
    pub fn service_path(&self, channel: Channel) -> String {
        format!("{SERVICE_ROOT}/{}/{}", self.instance, channel.name())
    }

    /// The iceoryx2 service name of a channel.
    pub fn service_name(&self, channel: Channel) -> Result<ServiceName> {
        let path = self.service_path(channel);
        ServiceName::new(&path).map_err(|e| anyhow::anyhow!("service name {path:?}: {e:?}"))
    }
}

/// The iceoryx2 resource prefix of session `instance`: `tandem_<instance>_`.
pub fn session_prefix(instance: &str) -> String {
    format!("{RESOURCE_PREFIX}{instance}_")
}

/// The iceoryx2 root folder of session `instance`: `<root>/tandem_<instance>`
/// inside `base`'s root folder (iceoryx2's default: `/tmp/iceoryx2`).
pub fn session_root(base: &Config, instance: &str) -> std::path::PathBuf {
    let root = String::from_utf8_lossy(base.global.root_path().as_bytes()).into_owned();
    std::path::Path::new(&root).join(format!("{RESOURCE_PREFIX}{instance}"))
}

/// Remove every iceoryx2 resource of session `cfg` (made by
/// [`IpcConfig::for_session`]): the stale resources of its dead nodes through
/// iceoryx2 (`Node::list`, `try_remove_stale_resources`), then whatever is left
/// under its prefix in `/dev/shm` and its root folder. Only call it when no
/// process of the session runs any more. Returns the paths removed by name.
pub fn remove_session_resources(cfg: &IpcConfig) -> Vec<std::path::PathBuf> {
    use iceoryx2::node::NodeState;
    let _ = iceoryx2::node::Node::<iceoryx2::prelude::ipc::Service>::list(cfg.iceoryx(), |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        iceoryx2::prelude::CallbackProgression::Continue
    });
    let prefix = String::from_utf8_lossy(cfg.iceoryx().global.prefix.as_bytes()).into_owned();
    let mut removed = Vec::new();
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for e in dir.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix)
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed.push(e.path());
            }
        }
    }
    let root = String::from_utf8_lossy(cfg.iceoryx().global.root_path().as_bytes()).into_owned();
    let root = std::path::PathBuf::from(root.trim_end_matches('/'));
    // Only a session's own folder (never iceoryx2's shared root).
    let own = root
        .file_name()
        .is_some_and(|n| n.to_string_lossy() == prefix.trim_end_matches('_'));
    if own && root.exists() && std::fs::remove_dir_all(&root).is_ok() {
        removed.push(root);
    }
    removed
}

/// The default instance: `$TANDEM_INSTANCE` or `default`.
pub fn default_instance() -> String {
    std::env::var(INSTANCE_ENV).unwrap_or_else(|_| "default".to_owned())
}

fn validate_instance(instance: &str) -> Result<()> {
    if instance.is_empty() || instance.len() > 64 {
        bail!(
            "instance name must have 1 to 64 characters, got {:?}",
            instance
        );
    }
    if !instance
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        bail!("instance name may only hold ASCII letters, digits, '-' and '_', got {instance:?}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_live_under_one_prefix() {
        let c = IpcConfig::with_iceoryx("t1", IpcConfig::builtin_iceoryx().unwrap()).unwrap();
        for ch in Channel::ALL {
            assert!(c.service_path(ch).starts_with("tandem/t1/"));
        }
        assert_eq!(c.service_path(Channel::Vision), "tandem/t1/vision");
        assert_eq!(c.iceoryx().global.prefix.as_bytes(), b"tandem_");
    }

    /// The shipped file is iceoryx2's defaults with tandem's prefix, every
    /// key written out (so the configuration in use can be read off it).
    #[test]
    fn the_shipped_config_is_the_defaults_with_the_prefix_in_full() {
        let mut expected = Config::default();
        expected.global.prefix = FileName::new(RESOURCE_PREFIX.as_bytes()).unwrap();
        let shipped = IpcConfig::builtin_iceoryx().unwrap();
        let full = toml::to_string(&expected).unwrap();
        assert_eq!(shipped, expected, "config/iceoryx2.toml should be:\n{full}");
        for line in full.lines().filter(|l| l.contains(" = ")) {
            let key = line.split(" = ").next().unwrap();
            assert!(
                SHIPPED_CONFIG.contains(&format!("{key} = ")),
                "{key} missing"
            );
        }
    }

    #[test]
    fn a_session_config_has_its_own_prefix_and_root_and_round_trips() {
        let base = IpcConfig::with_iceoryx("x", IpcConfig::builtin_iceoryx().unwrap()).unwrap();
        let s = base.for_session("run-7-0").unwrap();
        assert_eq!(s.iceoryx().global.prefix.as_bytes(), b"tandem_run-7-0_");
        let root = String::from_utf8_lossy(s.iceoryx().global.root_path().as_bytes()).into_owned();
        assert!(root.ends_with("/tandem_run-7-0/"), "{root}");
        let dir = std::env::temp_dir().join(format!("tandem-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("iceoryx2.toml");
        s.write_file(&f).unwrap();
        let back = IpcConfig::from_file("run-7-0", &f).unwrap();
        assert_eq!(back.iceoryx(), s.iceoryx());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bad_instance_names_are_refused() {
        let cfg = IpcConfig::builtin_iceoryx().unwrap();
        assert!(IpcConfig::with_iceoryx("", cfg.clone()).is_err());
        assert!(IpcConfig::with_iceoryx("a/b", cfg.clone()).is_err());
        assert!(IpcConfig::with_iceoryx("ok-1_x", cfg).is_ok());
    }
}
