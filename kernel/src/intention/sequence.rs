//! The sequence rule of seed 003 (§ "Operator intention estimation"): a
//! class is assigned once its probability stays above λ for a window of Δ
//! steps, so that one noisy step cannot flip the classification.
//!
//! Symbols: y_{t,c} the network's probability of class c at step t, λ the
//! confidence threshold, Δ the window. The paper assigns class c when there
//! is a t₀ with y_{t,c} > λ for every t ∈ [t₀, t₀ + Δ] — that is Δ + 1
//! consecutive steps, taken literally here. Online (design §12) the
//! assignment holds while the class stays above λ and lapses on the first
//! step it does not; another class takes over once it has its own window.
//! The paper's values: λ = 0.5, Δ = 40 at 100 Hz.

use super::lstm::{Class, CLASSES};
use crate::config::ConfigError;

/// λ and Δ.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct SequenceRule {
    /// λ ∈ [0, 1): the confidence a class must exceed.
    pub lambda: f64,
    /// Δ: the window, in network steps.
    pub delta: u16,
}

impl Default for SequenceRule {
    fn default() -> Self {
        SequenceRule {
            lambda: 0.5,
            delta: 40,
        }
    }
}

impl SequenceRule {
    /// Check the ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.lambda.is_finite() && (0.0..1.0).contains(&self.lambda)) {
            return Err(ConfigError::new("intention.lambda", "must be in [0, 1)"));
        }
        Ok(())
    }
}

/// One sequence's bookkeeping: each class's current run above λ and the
/// class assigned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SequenceState {
    runs: [u16; CLASSES],
    class: Option<Class>,
}

impl SequenceState {
    /// A new sequence: no runs, no class.
    pub const fn new() -> Self {
        SequenceState {
            runs: [0; CLASSES],
            class: None,
        }
    }

    /// Take step `y`; returns the class assigned after it.
    pub fn update(&mut self, rule: &SequenceRule, y: &[f64; CLASSES]) -> Option<Class> {
        for (run, &p) in self.runs.iter_mut().zip(y) {
            *run = if p > rule.lambda {
                run.saturating_add(1)
            } else {
                0
            };
        }
        let run_of = |c: Class| self.runs.get(c.index()).copied().unwrap_or(0);
        if let Some(c) = self.class {
            if run_of(c) == 0 {
                self.class = None;
            }
        }
        if self.class.is_none() {
            // With λ ≥ 0.5 at most one class can be above it; below 0.5 the
            // longest run wins, the first in class order on a tie.
            let window = u32::from(rule.delta) + 1;
            self.class = Class::ALL
                .iter()
                .copied()
                .filter(|c| u32::from(run_of(*c)) >= window)
                .max_by_key(|c| (run_of(*c), core::cmp::Reverse(c.index())));
        }
        self.class
    }

    /// The class assigned now.
    pub const fn class(&self) -> Option<Class> {
        self.class
    }

    /// Back to a new sequence.
    pub fn reset(&mut self) {
        *self = SequenceState::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn y(c: usize, p: f64) -> [f64; 4] {
        let mut v = [(1.0 - p) / 3.0; 4];
        v[c] = p;
        v
    }

    #[test]
    fn a_class_needs_delta_plus_one_steps_above_lambda() {
        let rule = SequenceRule::default();
        let mut s = SequenceState::new();
        for k in 0..40 {
            assert_eq!(s.update(&rule, &y(0, 0.8)), None, "step {k}");
        }
        assert_eq!(s.update(&rule, &y(0, 0.8)), Some(Class::Concorde));
        // One step at λ (not above) ends it; the next class starts from zero.
        assert_eq!(s.update(&rule, &y(0, 0.5)), None);
        for _ in 0..40 {
            assert_eq!(s.update(&rule, &y(2, 0.9)), None);
        }
        assert_eq!(s.update(&rule, &y(2, 0.9)), Some(Class::Opposite));
        // A spike of another class does not flip it while this one holds.
        let mut spike = y(2, 0.6);
        spike[3] = 0.4;
        assert_eq!(s.update(&rule, &spike), Some(Class::Opposite));
    }

    #[test]
    fn a_broken_run_starts_again() {
        let rule = SequenceRule {
            lambda: 0.5,
            delta: 3,
        };
        let mut s = SequenceState::new();
        for p in [0.9, 0.9, 0.9, 0.2, 0.9, 0.9, 0.9] {
            assert_eq!(s.update(&rule, &y(1, p)), None);
        }
        assert_eq!(s.update(&rule, &y(1, 0.9)), Some(Class::DeviationConcorde));
        assert!(SequenceRule {
            lambda: 1.0,
            delta: 3
        }
        .validate()
        .is_err());
    }
}
