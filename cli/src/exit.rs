//! The exit code of an interrupted run: `128 + N` for signal N (130
//! SIGINT, 143 SIGTERM, 129 SIGHUP). The other codes (0 pass, 1 a criterion
//! or a run failed, 2 usage or input error) and the mapping of an error to
//! its code are in [`crate::io`] ([`crate::io::exit_code`]).

/// An error ending `tandem` with a given exit code.
#[derive(Debug)]
pub struct Exit {
    /// The process's exit code.
    pub code: u8,
    /// What to print (after `error: `).
    pub message: String,
}

impl Exit {
    /// A run interrupted by `signal` (exit code `128 + signal`).
    pub fn interrupted(signal: i32, message: impl Into<String>) -> anyhow::Error {
        anyhow::Error::new(Exit {
            code: u8::try_from(128 + signal).unwrap_or(1),
            message: message.into(),
        })
    }
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Exit {}
