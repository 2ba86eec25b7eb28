//! `cargo xtask layers`: the crates' dependency direction, checked on the
//! resolved graph of `cargo metadata` (normal and build dependencies; a
//! crate's dev-dependencies are its tests' business):
//!
//! ```text
//! tandem-hal ← tandem-canopen
//!      ↑  ↖────── tandem-kernel ← tandem-contact (host-side planning layers)
//!      └──────────── tandem-sim (no clap, iceoryx2, socketcan anywhere below it)
//!                         ↑
//!                   tandem-hostio
//!                         ↑
//!                    tandem-cli   (nothing depends on it)
//! ```
//!
//! `tandem-contact` (seed 002's planner and interaction layer) sits beside
//! the kernel: it depends on the kernel and the HAL only; the simulation,
//! the host IO and the CLI may depend on it.

use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};

/// Each workspace crate and the workspace crates it may depend on.
pub const ALLOWED: &[(&str, &[&str])] = &[
    ("tandem-hal", &[]),
    ("tandem-canopen", &["tandem-hal"]),
    ("tandem-kernel", &["tandem-hal"]),
    ("tandem-contact", &["tandem-hal", "tandem-kernel"]),
    (
        "tandem-sim",
        &[
            "tandem-hal",
            "tandem-canopen",
            "tandem-kernel",
            "tandem-contact",
        ],
    ),
    (
        "tandem-hostio",
        &[
            "tandem-hal",
            "tandem-canopen",
            "tandem-kernel",
            "tandem-contact",
            "tandem-sim",
        ],
    ),
];

/// Crates that must not be anywhere below the simulation crate (and so
/// below `tandem-contact`, which the simulation may use).
pub const NOT_IN_SIM: &[&str] = &["clap", "iceoryx2", "socketcan"];

/// The crate nothing may depend on.
pub const TOP: &str = "tandem-cli";

/// The dependency graph by package name: name → (normal/build deps, all deps).
pub type Graph = BTreeMap<String, (BTreeSet<String>, BTreeSet<String>)>;

/// The graph of a `cargo metadata` document (with its `resolve` section).
pub fn graph(meta: &Value) -> Result<Graph> {
    let names: BTreeMap<&str, &str> = meta["packages"]
        .as_array()
        .context("cargo metadata: no packages")?
        .iter()
        .filter_map(|p| Some((p["id"].as_str()?, p["name"].as_str()?)))
        .collect();
    let mut g = Graph::new();
    for node in meta["resolve"]["nodes"]
        .as_array()
        .context("cargo metadata: no resolve graph")?
    {
        let Some(name) = node["id"].as_str().and_then(|id| names.get(id)) else {
            continue;
        };
        let entry = g.entry((*name).to_string()).or_default();
        for d in node["deps"].as_array().into_iter().flatten() {
            let Some(dep) = d["pkg"].as_str().and_then(|id| names.get(id)) else {
                continue;
            };
            entry.1.insert((*dep).to_string());
            let non_dev = d["dep_kinds"]
                .as_array()
                .into_iter()
                .flatten()
                .any(|k| k["kind"].as_str() != Some("dev"));
            if non_dev {
                entry.0.insert((*dep).to_string());
            }
        }
    }
    Ok(g)
}

/// Every crate below `root` through normal and build dependencies.
fn below(g: &Graph, root: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![root.to_string()];
    while let Some(n) = todo.pop() {
        for d in g.get(&n).map(|e| &e.0).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

/// Every violation of the layering, one line each (empty: the layering holds).
pub fn violations(g: &Graph) -> Vec<String> {
    let workspace: BTreeSet<&str> = ALLOWED
        .iter()
        .map(|(n, _)| *n)
        .chain([TOP, "tandem-system-tests", "xtask"])
        .collect();
    let mut out = Vec::new();
    for (krate, allowed) in ALLOWED {
        let Some((deps, _)) = g.get(*krate) else {
            out.push(format!("{krate}: not in the workspace graph"));
            continue;
        };
        for d in deps {
            if workspace.contains(d.as_str()) && !allowed.contains(&d.as_str()) {
                out.push(format!(
                    "{krate} depends on {d}; it may depend only on {allowed:?}"
                ));
            }
        }
    }
    for krate in ["tandem-sim", "tandem-contact"] {
        let under = below(g, krate);
        for bad in NOT_IN_SIM {
            if under.contains(*bad) {
                out.push(format!(
                    "{krate} pulls in {bad} (it must stay free of process and bus code)"
                ));
            }
        }
    }
    for (krate, (_, all)) in g {
        if all.contains(TOP) {
            out.push(format!("{krate} depends on {TOP}; nothing may"));
        }
    }
    out
}

/// `cargo xtask layers`.
pub fn layers() -> Result<()> {
    let out = crate::cargo()
        .args(["metadata", "--format-version", "1", "--locked"])
        .current_dir(crate::root())
        .output()
        .context("spawning cargo metadata")?;
    if !out.status.success() {
        bail!(
            "cargo metadata failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let meta: Value = serde_json::from_slice(&out.stdout).context("parsing cargo metadata")?;
    let v = violations(&graph(&meta)?);
    if !v.is_empty() {
        bail!("the crate layering does not hold:\n  {}", v.join("\n  "));
    }
    eprintln!("xtask: layering holds: hal ← canopen, kernel ← contact, kernel ← sim ← hostio ← cli; sim and contact free of {NOT_IN_SIM:?}; nothing depends on {TOP}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(edges: &[(&str, &str, bool)]) -> Graph {
        let mut g = Graph::new();
        for (n, _) in ALLOWED {
            g.entry((*n).into()).or_default();
        }
        for (a, b, dev) in edges {
            let e = g.entry((*a).into()).or_default();
            e.1.insert((*b).into());
            if !dev {
                e.0.insert((*b).into());
            }
            g.entry((*b).into()).or_default();
        }
        g
    }

    #[test]
    fn the_intended_graph_passes() {
        let ok = g(&[
            ("tandem-canopen", "tandem-hal", false),
            ("tandem-kernel", "tandem-hal", false),
            ("tandem-sim", "tandem-kernel", false),
            ("tandem-sim", "rand", false),
            ("tandem-contact", "tandem-kernel", false),
            ("tandem-contact", "pathfinding", false),
            ("tandem-sim", "tandem-contact", false),
            ("tandem-cli", "tandem-contact", false),
            ("tandem-hostio", "tandem-sim", false),
            ("tandem-hostio", "iceoryx2", false),
            ("tandem-cli", "tandem-hostio", false),
            ("tandem-cli", "clap", false),
            // a dev-dependency upward is a test's business
            ("tandem-kernel", "tandem-sim", true),
        ]);
        assert_eq!(violations(&ok), Vec::<String>::new());
    }

    #[test]
    fn each_kind_of_violation_is_named() {
        let bad = g(&[
            ("tandem-kernel", "tandem-canopen", false),
            ("tandem-sim", "tandem-hostio", false),
            ("tandem-sim", "helper", false),
            ("helper", "clap", false),
            ("tandem-system-tests", "tandem-cli", true),
            ("tandem-contact", "tandem-sim", false),
            ("tandem-contact", "iceoryx2", false),
        ]);
        let v = violations(&bad).join("\n");
        assert!(v.contains("tandem-kernel depends on tandem-canopen"), "{v}");
        assert!(v.contains("tandem-sim depends on tandem-hostio"), "{v}");
        assert!(v.contains("tandem-sim pulls in clap"), "{v}");
        assert!(
            v.contains("tandem-system-tests depends on tandem-cli"),
            "{v}"
        );
        assert!(v.contains("tandem-contact depends on tandem-sim"), "{v}");
        assert!(v.contains("tandem-contact pulls in iceoryx2"), "{v}");
    }
}
