//! Puts `memory.x` on the linker's path and embeds the session named by
//! `TANDEM_SESSION` (a `tandem record` file; an empty session without it).

use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR"));
    std::fs::copy("memory.x", out.join("memory.x")).expect("memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rustc-link-arg=-Tlink.x");
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-env-changed=TANDEM_SESSION");
    let bytes = match std::env::var("TANDEM_SESSION") {
        Ok(p) if !p.is_empty() => {
            println!("cargo:rerun-if-changed={p}");
            std::fs::read(&p).unwrap_or_else(|e| panic!("reading TANDEM_SESSION {p}: {e}"))
        }
        _ => Vec::new(),
    };
    std::fs::write(out.join("session.bin"), &bytes).expect("session.bin");
    std::fs::write(
        out.join("session_len.rs"),
        format!(
            "/// Bytes of the embedded session.\npub const SESSION_LEN: usize = {};\n",
            bytes.len()
        ),
    )
    .expect("session_len.rs");
}
