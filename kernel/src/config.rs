//! Configuration errors shared by every module.
//!
//! Each module has its own `…Config` with a checked constructor
//! (`…Config::validate` or a builder returning `Result`). An invalid value is
//! reported as a [`ConfigError`] naming the field, so a configuration that
//! exists is a valid one.

/// A configuration value was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConfigError {
    /// The offending field, as a dotted path (e.g. `"admittance.mass[2]"`).
    pub field: &'static str,
    /// What is wrong with it.
    pub problem: &'static str,
}

impl ConfigError {
    /// A new error for `field`.
    pub const fn new(field: &'static str, problem: &'static str) -> Self {
        ConfigError { field, problem }
    }
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "invalid config `{}`: {}", self.field, self.problem)
    }
}

/// `Ok(())` if `v` is finite, else an error for `field`.
pub fn finite(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(field, "must be finite"))
    }
}

/// `Ok(())` if `v` is finite and > 0.
pub fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, "must be finite and > 0"))
    }
}

/// `Ok(())` if `v` is finite and ≥ 0.
pub fn non_negative(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, "must be finite and >= 0"))
    }
}

/// `Ok(())` if `lo ≤ v ≤ hi` and `v` is finite.
pub fn in_range(field: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::new(field, "out of range"))
    }
}
