//! Exit codes of `tandem` (docs/sessions.md): 0 success (every criterion
//! passed), 1 a criterion or a run failed, 2 a usage or input error found
//! before anything started, `128 + N` a run interrupted by signal N (130
//! SIGINT, 143 SIGTERM, 129 SIGHUP). An error that carries [`Exit`] ends the
//! process with its code; any other error with 1.

/// An error ending `tandem` with a given exit code.
#[derive(Debug)]
pub struct Exit {
    /// The process's exit code.
    pub code: u8,
    /// What to print (after `error: `).
    pub message: String,
}

impl Exit {
    /// A usage or input error (exit code 2).
    pub fn usage(message: impl Into<String>) -> anyhow::Error {
        anyhow::Error::new(Exit {
            code: 2,
            message: message.into(),
        })
    }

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

/// The exit code of an error: its [`Exit`] code, else 1.
pub fn code_of(e: &anyhow::Error) -> u8 {
    e.downcast_ref::<Exit>().map_or(1, |x| x.code)
}
