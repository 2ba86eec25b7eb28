//! Kernel modules: find `.ko` files by name, read their dependencies from the
//! `.modinfo` section (`depends=a,b`), and order them for `insmod`.
//!
//! Debian's package ships no `modules.dep` (depmod runs at install time, and we
//! never install), so the dependency list comes from the modules themselves.

use anyhow::{bail, Context, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Module names with `-` and `_` treated alike, as the kernel does.
pub fn normalize(name: &str) -> String {
    name.replace('-', "_")
}

/// Modules of one kernel, by normalized name.
#[derive(Debug, Default)]
pub struct ModuleIndex {
    paths: BTreeMap<String, PathBuf>,
    builtin: BTreeSet<String>,
}

fn module_stem(file: &str) -> Option<&str> {
    [".ko", ".ko.xz", ".ko.zst", ".ko.gz"].iter().find_map(|ext| file.strip_suffix(ext))
}

fn walk(dir: &Path, out: &mut BTreeMap<String, PathBuf>) -> Result<()> {
    for entry in fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let entry = entry?;
        let path = entry.path();
        if entry.file_type()?.is_dir() {
            walk(&path, out)?;
        } else if let Some(stem) = path.file_name().and_then(|n| n.to_str()).and_then(module_stem) {
            out.insert(normalize(stem), path.clone());
        }
    }
    Ok(())
}

/// Read a module's bytes, decompressing `.ko.xz` with `xz`.
fn read_module(path: &Path) -> Result<Vec<u8>> {
    let name = path.to_string_lossy();
    if name.ends_with(".ko") {
        return fs::read(path).with_context(|| format!("reading {}", path.display()));
    }
    let tool = if name.ends_with(".xz") {
        "xz"
    } else if name.ends_with(".zst") {
        "zstd"
    } else {
        "gzip"
    };
    let out = Command::new(tool).arg("-dc").arg(path).output().with_context(|| format!("spawning {tool}"))?;
    if !out.status.success() {
        bail!("{tool} -dc {} failed", path.display());
    }
    Ok(out.stdout)
}

/// The `depends=` entry of a module's `.modinfo`, as normalized names.
pub fn depends(ko: &[u8]) -> Vec<String> {
    const KEY: &[u8] = b"\0depends=";
    let Some(at) = ko.windows(KEY.len()).position(|w| w == KEY) else {
        return Vec::new();
    };
    let rest = ko.get(at + KEY.len()..).unwrap_or_default();
    let end = rest.iter().position(|&b| b == 0).unwrap_or(rest.len());
    String::from_utf8_lossy(rest.get(..end).unwrap_or_default())
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(normalize)
        .collect()
}

impl ModuleIndex {
    /// Index an unpacked `lib/modules/<release>` tree.
    pub fn scan(tree: &Path) -> Result<Self> {
        let mut paths = BTreeMap::new();
        walk(&tree.join("kernel"), &mut paths).with_context(|| format!("no modules under {}", tree.display()))?;
        let builtin = fs::read_to_string(tree.join("modules.builtin"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| l.rsplit('/').next().and_then(module_stem).map(normalize))
            .collect();
        Ok(Self { paths, builtin })
    }

    /// Index a flat folder written by [`Self::copy_plain`] and [`Self::write_builtin`].
    pub fn scan_plain(dir: &Path) -> Result<Self> {
        let mut paths = BTreeMap::new();
        walk(dir, &mut paths)?;
        let builtin = fs::read_to_string(dir.join("builtin")).unwrap_or_default().lines().map(normalize).collect();
        Ok(Self { paths, builtin })
    }

    /// Path of a module file.
    pub fn path(&self, name: &str) -> Option<PathBuf> {
        self.paths.get(&normalize(name)).cloned()
    }

    /// Modules to load for `roots`, dependencies first, skipping built-ins and
    /// those in `loaded`. Errors name the module that is missing and who needs it.
    pub fn load_order(&self, roots: &[&str], loaded: &[String]) -> Result<Vec<String>> {
        let mut order = Vec::new();
        let mut done: BTreeSet<String> = loaded.iter().map(|s| normalize(s)).collect();
        for root in roots {
            self.visit(&normalize(root), "the VM", &mut done, &mut BTreeSet::new(), &mut order)?;
        }
        Ok(order)
    }

    fn visit(
        &self,
        name: &str,
        needed_by: &str,
        done: &mut BTreeSet<String>,
        stack: &mut BTreeSet<String>,
        order: &mut Vec<String>,
    ) -> Result<()> {
        if done.contains(name) || self.builtin.contains(name) {
            return Ok(());
        }
        if !stack.insert(name.to_string()) {
            bail!("kernel module dependency cycle at {name}");
        }
        let path = self
            .paths
            .get(name)
            .with_context(|| format!("kernel module {name} (needed by {needed_by}) is neither a .ko nor built in"))?;
        for dep in depends(&read_module(path)?) {
            self.visit(&dep, name, done, stack, order)?;
        }
        stack.remove(name);
        done.insert(name.to_string());
        order.push(name.to_string());
        Ok(())
    }

    /// Copy (decompressing) a module to `dir/<name>.ko`.
    pub fn copy_plain(&self, name: &str, dir: &Path) -> Result<()> {
        let path = self.path(name).with_context(|| format!("kernel module {name} not found"))?;
        fs::write(dir.join(format!("{}.ko", normalize(name))), read_module(&path)?)?;
        Ok(())
    }

    /// Save the built-in list next to copied modules.
    pub fn write_builtin(&self, file: &Path) -> Result<()> {
        let text: String = self.builtin.iter().map(|b| format!("{b}\n")).collect();
        fs::write(file, text)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depends_is_read_from_modinfo() {
        let ko = b"\x7fELF....\0license=GPL\0depends=can-dev,can\0name=vcan\0";
        assert_eq!(depends(ko), vec!["can_dev".to_string(), "can".to_string()]);
        assert!(depends(b"\0depends=\0name=can\0").is_empty());
        assert!(depends(b"no modinfo").is_empty());
    }

    #[test]
    fn load_order_puts_dependencies_first_and_names_missing_ones() {
        let dir = std::env::temp_dir().join(format!("xtask-kmod-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        fs::write(dir.join("vcan.ko"), b"\0depends=can-dev\0").unwrap();
        fs::write(dir.join("can_dev.ko"), b"\0depends=\0").unwrap();
        fs::write(dir.join("can_raw.ko"), b"\0depends=can,missing_mod\0").unwrap();
        fs::write(dir.join("can.ko"), b"\0depends=\0").unwrap();
        fs::write(dir.join("builtin"), "virtio\n").unwrap();
        let index = ModuleIndex::scan_plain(&dir).unwrap();
        assert_eq!(index.load_order(&["vcan", "virtio"], &[]).unwrap(), vec!["can_dev", "vcan"]);
        assert_eq!(index.load_order(&["vcan"], &["can-dev".into()]).unwrap(), vec!["vcan"]);
        let err = index.load_order(&["can-raw"], &[]).unwrap_err().to_string();
        assert!(err.contains("missing_mod") && err.contains("needed by can_raw"), "{err}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
