//! `cargo xtask vm-setup`: host packages, Debian's stock kernel and the
//! initramfs, cached under `.vm/<kernel package>_<version>/`.
//!
//! Steps (each idempotent, each failing with the name of what is missing):
//! 1. Debian packages `qemu-system-x86 busybox-static can-utils cpio xz-utils`
//!    (installed with `apt-get install` when missing; `apt-get update` runs at
//!    most once per invocation, and only when something has to be fetched).
//! 2. The kernel package that `apt-cache depends linux-image-amd64` names, fetched
//!    with `apt-get download` and unpacked with `dpkg -x` (never installed).
//! 3. The uncompressed kernel: the xz payload inside `vmlinuz` (an ELF `vmlinux`
//!    with a PVH entry point that QEMU boots directly, ~2× faster under TCG).
//! 4. The `.ko` modules for virtio/9p and CAN, found with their dependencies
//!    (read from each module's `.modinfo` `depends=`), and an uncompressed newc
//!    initramfs with a static busybox and the init script of [`super::init`].

use super::{cpio, init, kmod};
use anyhow::{bail, Context, Result};
use std::cell::Cell;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Debian packages the harness needs on the host, with a file each provides.
pub const HOST_PACKAGES: &[(&str, &str)] = &[
    ("qemu-system-x86", "/usr/bin/qemu-system-x86_64"),
    ("busybox-static", "/bin/busybox"),
    ("can-utils", "/usr/bin/candump"),
    ("cpio", "/usr/bin/cpio"),
    ("xz-utils", "/usr/bin/xz"),
];

/// Wait for a concurrent apt/dpkg (another job on the machine) instead of failing.
const APT_LOCK_WAIT: &str = "DPkg::Lock::Timeout=300";

/// The metapackage whose dependency names the stock kernel package.
const KERNEL_META: &str = "linux-image-amd64";

/// Modules loaded first (so the run share can be mounted and errors reported).
pub const STAGE1_MODULES: &[&str] = &["virtio_pci", "9pnet_virtio", "9p"];
/// CAN modules loaded next; `can_bcm` is there for python-can's cyclic sends.
pub const STAGE2_MODULES: &[&str] = &["can_dev", "can", "can_raw", "can_bcm", "vcan"];

/// A ready-to-boot VM image.
#[derive(Debug, Clone)]
pub struct VmImage {
    /// Kernel to pass to `-kernel` (the uncompressed `vmlinux` when available).
    pub kernel: PathBuf,
    /// The uncompressed newc initramfs.
    pub initramfs: PathBuf,
    /// Kernel release, e.g. `6.1.0-48-amd64`.
    pub release: String,
}

/// Workspace root (parent of `xtask/`).
pub fn root() -> PathBuf {
    crate::root()
}

/// `.vm/` cache folder in the workspace root (git-ignored), or `TANDEM_VM_CACHE`.
pub fn cache_dir() -> PathBuf {
    match std::env::var_os("TANDEM_VM_CACHE") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => root().join(".vm"),
    }
}

/// Remove images and .debs of other kernel versions (superseded by an update).
fn prune_other_kernels(cache: &Path, key: &str, keep_deb: &Path) {
    let Ok(entries) = fs::read_dir(cache) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("linux-image-") && name != key {
            eprintln!("vm-setup: removing superseded {}", e.path().display());
            let _ = fs::remove_dir_all(e.path());
        }
    }
    let Ok(debs) = fs::read_dir(cache.join("dl")) else {
        return;
    };
    for e in debs.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.ends_with(".deb") && Some(e.file_name().as_os_str()) != keep_deb.file_name() {
            let _ = fs::remove_file(e.path());
        }
    }
}

fn is_root() -> bool {
    // `id -u` is coreutils; no libc dependency needed.
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

struct Apt {
    updated: Cell<bool>,
}

impl Apt {
    fn update_once(&self) -> Result<()> {
        if self.updated.get() {
            return Ok(());
        }
        if !is_root() {
            bail!("vm-setup needs `apt-get update` but is not running as root");
        }
        eprintln!("vm-setup: $ apt-get update");
        let st = Command::new("apt-get")
            .args(["update", "-q", "-o", APT_LOCK_WAIT])
            .stdout(Stdio::null())
            .status()
            .context("spawning apt-get update (is this a Debian/Ubuntu host?)")?;
        if !st.success() {
            bail!("`apt-get update` failed with {st}");
        }
        self.updated.set(true);
        Ok(())
    }
}

fn package_installed(pkg: &str) -> bool {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Status}", pkg])
        .stderr(Stdio::null())
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
        .unwrap_or(false)
}

fn ensure_host_packages(apt: &Apt) -> Result<()> {
    let missing: Vec<&str> = HOST_PACKAGES
        .iter()
        .filter(|(pkg, file)| !(package_installed(pkg) && Path::new(file).exists()))
        .map(|(pkg, _)| *pkg)
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    if !is_root() {
        bail!(
            "vm-setup: missing Debian packages {missing:?}; run as root or `apt-get install {}`",
            missing.join(" ")
        );
    }
    apt.update_once()?;
    eprintln!(
        "vm-setup: $ apt-get install -y --no-install-recommends {}",
        missing.join(" ")
    );
    let st = Command::new("apt-get")
        .args([
            "install",
            "-y",
            "-q",
            "--no-install-recommends",
            "-o",
            APT_LOCK_WAIT,
        ])
        .args(&missing)
        .env("DEBIAN_FRONTEND", "noninteractive")
        .stdout(Stdio::null())
        .status()
        .context("spawning apt-get install")?;
    if !st.success() {
        bail!("`apt-get install {}` failed with {st}", missing.join(" "));
    }
    for (pkg, file) in HOST_PACKAGES {
        if !Path::new(file).exists() {
            bail!("package {pkg} is installed but {file} is missing");
        }
    }
    Ok(())
}

/// The kernel package name and candidate version, e.g.
/// (`linux-image-6.1.0-48-amd64`, `6.1.170-1`).
///
/// `apt-cache` takes seconds, so the answer is remembered in `.vm/kernel-package`
/// together with a fingerprint of the apt lists; `apt-get update` invalidates it.
fn kernel_package(apt: &Apt) -> Result<(String, String)> {
    let memo = cache_dir().join("kernel-package");
    let lists = apt_lists_fingerprint();
    if let Ok(text) = fs::read_to_string(&memo) {
        let mut l = text.lines();
        if let (Some(fp), Some(name), Some(version)) = (l.next(), l.next(), l.next()) {
            if fp == lists && !name.is_empty() && !version.is_empty() {
                return Ok((name.into(), version.into()));
            }
        }
    }
    let found = kernel_package_query(apt)?;
    fs::create_dir_all(cache_dir())?;
    fs::write(
        &memo,
        format!("{}\n{}\n{}\n", apt_lists_fingerprint(), found.0, found.1),
    )?;
    Ok(found)
}

/// Names, sizes and modification times of the apt package lists.
fn apt_lists_fingerprint() -> String {
    let mut entries: Vec<String> = fs::read_dir("/var/lib/apt/lists")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let m = e.metadata().ok()?;
            let t = m
                .modified()
                .ok()?
                .duration_since(std::time::UNIX_EPOCH)
                .ok()?
                .as_secs();
            Some(format!(
                "{}:{}:{}",
                e.file_name().to_string_lossy(),
                m.len(),
                t
            ))
        })
        .collect();
    entries.sort();
    format!("lists {}", entries.join(" "))
}

fn kernel_package_query(apt: &Apt) -> Result<(String, String)> {
    let query = || -> Option<(String, String)> {
        let out = Command::new("apt-cache")
            .args(["depends", KERNEL_META])
            .output()
            .ok()?;
        let text = String::from_utf8_lossy(&out.stdout);
        let name = text
            .lines()
            .filter_map(|l| l.trim().strip_prefix("Depends:"))
            .map(str::trim)
            .find(|p| p.starts_with("linux-image-"))?
            .to_string();
        let out = Command::new("apt-cache")
            .args(["show", "--no-all-versions", &name])
            .output()
            .ok()?;
        let version = String::from_utf8_lossy(&out.stdout)
            .lines()
            .find_map(|l| l.strip_prefix("Version:"))?
            .trim()
            .to_string();
        Some((name, version))
    };
    if let Some(found) = query() {
        return Ok(found);
    }
    apt.update_once()?;
    query()
        .with_context(|| format!("`apt-cache depends {KERNEL_META}` names no linux-image package"))
}

fn download_deb(apt: &Apt, name: &str, version: &str, dl: &Path) -> Result<PathBuf> {
    fs::create_dir_all(dl)?;
    let find = || -> Option<PathBuf> {
        // apt-get download names it NAME_VERSION_ARCH.deb with ':' escaped as %3a.
        let prefix = format!("{name}_{}_", version.replace(':', "%3a"));
        fs::read_dir(dl)
            .ok()?
            .flatten()
            .map(|e| e.path())
            .find(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(&prefix) && n.ends_with(".deb"))
            })
    };
    if let Some(deb) = find() {
        return Ok(deb);
    }
    let try_download = || -> Result<bool> {
        eprintln!("vm-setup: $ apt-get download {name}={version}");
        let st = Command::new("apt-get")
            .args([
                "download",
                "-q",
                "-o",
                "APT::Sandbox::User=root",
                &format!("{name}={version}"),
            ])
            .current_dir(dl)
            .stdout(Stdio::null())
            .status()
            .context("spawning apt-get download")?;
        Ok(st.success())
    };
    if !try_download()? {
        // Stale package lists give 404s: refresh once and retry.
        apt.update_once()?;
        if !try_download()? {
            bail!("`apt-get download {name}={version}` failed");
        }
    }
    find().with_context(|| {
        format!(
            "apt-get download {name} produced no .deb in {}",
            dl.display()
        )
    })
}

/// Extract the xz payload of a bzImage: the first xz stream inside it.
pub fn extract_vmlinux(vmlinuz: &Path, out: &Path) -> Result<()> {
    const XZ_MAGIC: &[u8] = &[0xFD, b'7', b'z', b'X', b'Z', 0x00];
    let image = fs::read(vmlinuz).with_context(|| format!("reading {}", vmlinuz.display()))?;
    let offset = image
        .windows(XZ_MAGIC.len())
        .position(|w| w == XZ_MAGIC)
        .with_context(|| {
            format!(
                "{} has no xz payload (kernel compressed otherwise?)",
                vmlinuz.display()
            )
        })?;
    let payload = image.get(offset..).unwrap_or_default();
    let mut child = Command::new("xz")
        .args(["-dc", "--single-stream"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("spawning xz (package xz-utils)")?;
    let mut stdin = child.stdin.take().context("xz stdin")?;
    let payload = payload.to_vec();
    let writer = std::thread::spawn(move || {
        use std::io::Write;
        // xz stops reading after the stream; a broken pipe on the trailer is expected.
        let _ = stdin.write_all(&payload);
    });
    let output = child.wait_with_output().context("running xz")?;
    let _ = writer.join();
    if !output.status.success() || !output.stdout.starts_with(b"\x7fELF") {
        bail!(
            "xz could not decompress the kernel payload of {}: {}",
            vmlinuz.display(),
            String::from_utf8_lossy(&output.stderr)
        );
    }
    let tmp = out.with_extension("tmp");
    fs::write(&tmp, &output.stdout)?;
    fs::rename(&tmp, out)?;
    Ok(())
}

/// Everything the initramfs is made of, as text; a change rebuilds it.
fn initramfs_stamp(busybox: &Path, modules: &[(String, PathBuf)]) -> Result<String> {
    let meta = fs::metadata(busybox).with_context(|| format!("{}", busybox.display()))?;
    let mut s = format!("busybox {} {}\n", busybox.display(), meta.len());
    for (name, path) in modules {
        s.push_str(&format!("module {name} {}\n", path.display()));
    }
    s.push_str(init::INIT_SCRIPT);
    Ok(s)
}

/// Install what is missing and return the cached image; fast when cached.
pub fn setup() -> Result<VmImage> {
    let apt = Apt {
        updated: Cell::new(false),
    };
    ensure_host_packages(&apt)?;
    let (name, version) = kernel_package(&apt)?;
    let cache = cache_dir();
    let key = format!("{name}_{version}").replace([':', '/'], "_");
    let dir = cache.join(&key);
    let release = name.trim_start_matches("linux-image-").to_string();
    let vmlinux = dir.join("vmlinux");
    let modules_dir = dir.join("modules");
    let modules_done = dir.join("modules.done");

    if !(vmlinux.exists() && modules_done.exists()) {
        let deb = download_deb(&apt, &name, &version, &cache.join("dl"))?;
        let unpack = dir.join("unpack");
        let _ = fs::remove_dir_all(&unpack);
        fs::create_dir_all(&unpack)?;
        eprintln!("vm-setup: $ dpkg -x {} {}", deb.display(), unpack.display());
        let st = Command::new("dpkg")
            .arg("-x")
            .arg(&deb)
            .arg(&unpack)
            .status()
            .context("spawning dpkg -x")?;
        if !st.success() {
            bail!("`dpkg -x {}` failed with {st}", deb.display());
        }
        let vmlinuz = unpack.join("boot").join(format!("vmlinuz-{release}"));
        if !vmlinuz.exists() {
            bail!("{} has no boot/vmlinuz-{release}", deb.display());
        }
        fs::copy(&vmlinuz, dir.join("vmlinuz"))?;
        if let Ok(config) = fs::read(unpack.join("boot").join(format!("config-{release}"))) {
            fs::write(dir.join("config"), config)?;
        }
        eprintln!("vm-setup: extracting the uncompressed kernel from vmlinuz-{release}");
        extract_vmlinux(&vmlinuz, &vmlinux)?;
        // Keep only the modules the VM may need; drop the ~400 MB unpack.
        let tree = unpack.join("lib").join("modules").join(&release);
        let index = kmod::ModuleIndex::scan(&tree)?;
        let _ = fs::remove_dir_all(&modules_dir);
        fs::create_dir_all(&modules_dir)?;
        let wanted: Vec<&str> = STAGE1_MODULES
            .iter()
            .chain(STAGE2_MODULES)
            .copied()
            .collect();
        let order = index.load_order(&wanted, &[])?;
        for m in &order {
            index.copy_plain(m, &modules_dir)?;
        }
        index.write_builtin(&modules_dir.join("builtin"))?;
        fs::remove_dir_all(&unpack)?;
        fs::write(&modules_done, "")?;
        prune_other_kernels(&cache, &key, &deb);
    }

    let index = kmod::ModuleIndex::scan_plain(&modules_dir)?;
    let stage1 = index.load_order(STAGE1_MODULES, &[])?;
    let stage2 = index.load_order(STAGE2_MODULES, &stage1)?;
    let busybox = PathBuf::from("/bin/busybox");
    let all: Vec<(String, PathBuf)> = stage1
        .iter()
        .chain(&stage2)
        .map(|m| (m.clone(), index.path(m).unwrap_or_default()))
        .collect();
    let stamp = initramfs_stamp(&busybox, &all)?;
    let initramfs = dir.join("initramfs.cpio");
    let stamp_path = dir.join("initramfs.stamp");
    if !(initramfs.exists()
        && fs::read_to_string(&stamp_path).ok().as_deref() == Some(stamp.as_str()))
    {
        eprintln!(
            "vm-setup: building {} (busybox + {} modules)",
            initramfs.display(),
            all.len()
        );
        build_initramfs(&busybox, &index, &stage1, &stage2, &initramfs)?;
        fs::write(&stamp_path, &stamp)?;
    }
    Ok(VmImage {
        kernel: vmlinux,
        initramfs,
        release,
    })
}

fn build_initramfs(
    busybox: &Path,
    index: &kmod::ModuleIndex,
    stage1: &[String],
    stage2: &[String],
    out: &Path,
) -> Result<()> {
    let mut a = cpio::Archive::default();
    for d in [
        "bin",
        "dev",
        "proc",
        "sys",
        "tmp",
        "host",
        "share",
        "lib",
        "lib/modules",
        "etc",
    ] {
        a.dir(d);
    }
    a.char_dev("dev/console", 5, 1);
    a.char_dev("dev/null", 1, 3);
    let bb = fs::read(busybox)
        .with_context(|| format!("reading {} (package busybox-static)", busybox.display()))?;
    a.file("bin/busybox", 0o755, bb);
    let list = Command::new(busybox)
        .arg("--list")
        .output()
        .context("running busybox --list")?;
    let applets = String::from_utf8_lossy(&list.stdout);
    let mut n = 0;
    for applet in applets.lines().map(str::trim) {
        // `--list` includes `busybox` itself: don't link it over itself.
        if applet.is_empty() || applet == "busybox" || applet.contains('/') {
            continue;
        }
        a.symlink(&format!("bin/{applet}"), "busybox");
        n += 1;
    }
    if n < 50 {
        bail!(
            "busybox --list gave only {n} applets; is {} the static busybox?",
            busybox.display()
        );
    }
    a.symlink("sbin", "bin");
    for (list_name, mods) in [
        ("etc/modules.stage1", stage1),
        ("etc/modules.stage2", stage2),
    ] {
        let mut text = String::new();
        for m in mods {
            let file = format!("{m}.ko");
            let path = index
                .path(m)
                .with_context(|| format!("module {m} missing from the cache"))?;
            a.file(&format!("lib/modules/{file}"), 0o644, fs::read(&path)?);
            text.push_str(&file);
            text.push('\n');
        }
        a.file(list_name, 0o644, text.into_bytes());
    }
    a.file("init", 0o755, init::INIT_SCRIPT.as_bytes().to_vec());
    let tmp = out.with_extension("tmp");
    fs::write(&tmp, a.finish())?;
    fs::rename(&tmp, out)?;
    Ok(())
}
