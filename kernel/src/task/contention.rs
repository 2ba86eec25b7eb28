//! Attention-based contention among the working memory's behaviours
//! (seed 003 eq. 1–5, design §12).
//!
//! Symbols: behaviour i has a task-based influence t_i (what the working
//! memory's other nodes contribute, eq. 1's terms w_{i,j} c_j for j ≠ i), an
//! accessibility a_i (eq. 4) and a human-based influence h_i (eq. 5), the
//! latter two combined into the external contribution c_{i,i} (eq. 3). Its
//! activation is μ_i = t_i + c_{i,i} (eq. 1 with the self-weight w_{i,i} =
//! 1), and the winner is the eligible behaviour of highest activation (eq.
//! 2, winner takes all).
//!
//! - eq. 1: μ_b = Σ_i w_{i,b} c_{i,b} ([`activation`]);
//! - eq. 2: b_win = argmax_b μ_b over enabled behaviours that contend for
//!   the arm ([`winner`]; a tie goes to the lower index);
//! - eq. 3: c_{i,i} = m_h h_i + m_a a_i, m_a = 1 − m_h ([`external`]);
//! - eq. 4: a_i = (d_MAX − d(i)) / d_MAX, d(i) the length of the trajectory
//!   to target i, clamped to [0, 1] ([`accessibility`]);
//! - eq. 5: h_i = max(0, s_h(i) − λ) / (1 − λ) ([`human_influence`]).

use crate::config::ConfigError;

/// The balance between human guidance and accessibility (seed 003's
/// interaction balances; m_h of eq. 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum Balance {
    /// m_a ≫ m_h: 85–15 (the paper's target-guided example).
    TargetGuided,
    /// m_a ≈ m_h: 60–40.
    #[default]
    Balanced,
    /// m_h ≫ m_a: 25–75.
    HumanGuided,
}

impl Balance {
    /// m_h of the balance.
    pub const fn human_weight(self) -> f64 {
        match self {
            Balance::TargetGuided => 0.15,
            Balance::Balanced => 0.40,
            Balance::HumanGuided => 0.75,
        }
    }
}

/// The contention's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct ContentionConfig {
    /// d_MAX of eq. 4, m: a target this far (along its trajectory) or
    /// farther has no accessibility.
    pub d_max: f64,
    /// λ of eq. 5: the human score below which guidance has no influence.
    pub lambda: f64,
}

impl Default for ContentionConfig {
    fn default() -> Self {
        ContentionConfig {
            d_max: 1.0,
            lambda: 0.5,
        }
    }
}

impl ContentionConfig {
    /// Check the ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.d_max.is_finite() && self.d_max > 0.0) {
            return Err(ConfigError::new("task.contention.d_max", "must be > 0"));
        }
        if !(self.lambda.is_finite() && (0.0..1.0).contains(&self.lambda)) {
            return Err(ConfigError::new(
                "task.contention.lambda",
                "must be in [0, 1)",
            ));
        }
        Ok(())
    }
}

/// eq. 4: a_i = (d_MAX − d) / d_MAX, clamped to [0, 1] (a non-finite d
/// gives 0).
pub fn accessibility(d: f64, d_max: f64) -> f64 {
    let a = (d_max - d) / d_max;
    if a.is_finite() {
        a.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// eq. 5: h_i = max(0, s_h − λ) / (1 − λ), with s_h clamped to [0, 1].
pub fn human_influence(s_h: f64, lambda: f64) -> f64 {
    let s = if s_h.is_finite() {
        s_h.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let h = (s - lambda).max(0.0) / (1.0 - lambda);
    if h.is_finite() {
        h
    } else {
        0.0
    }
}

/// eq. 3: c_{i,i} = m_h h + (1 − m_h) a, m_h clamped to [0, 1].
pub fn external(m_h: f64, h: f64, a: f64) -> f64 {
    let m = m_h.clamp(0.0, 1.0);
    m * h + (1.0 - m) * a
}

/// eq. 1: μ = Σ w c over `(w, c)` terms.
pub fn activation(terms: &[(f64, f64)]) -> f64 {
    terms.iter().map(|(w, c)| w * c).sum()
}

/// eq. 2: the index of the highest activation among the eligible entries
/// `(μ, eligible)`; `None` when none is eligible. A tie goes to the lower
/// index; a non-finite activation is never chosen.
pub fn winner(entries: impl IntoIterator<Item = (f64, bool)>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, (mu, ok)) in entries.into_iter().enumerate() {
        if !ok || !mu.is_finite() {
            continue;
        }
        match best {
            Some((_, b)) if mu <= b => {}
            _ => best = Some((i, mu)),
        }
    }
    best.map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equations_against_hand_computed_values() {
        // eq. 4: d_MAX = 2 m
        assert_eq!(accessibility(0.5, 2.0), 0.75);
        assert_eq!(accessibility(0.0, 2.0), 1.0);
        assert_eq!(accessibility(2.5, 2.0), 0.0);
        assert_eq!(accessibility(f64::NAN, 2.0), 0.0);
        // eq. 5: λ = 0.5
        assert_eq!(human_influence(0.4, 0.5), 0.0);
        assert_eq!(human_influence(0.5, 0.5), 0.0);
        assert!((human_influence(0.8, 0.5) - 0.6).abs() < 1e-15);
        assert_eq!(human_influence(1.0, 0.5), 1.0);
        // eq. 3: 25–75 balance
        assert!((external(0.75, 0.6, 0.2) - (0.75 * 0.6 + 0.25 * 0.2)).abs() < 1e-15);
        assert_eq!(external(0.0, 0.9, 0.3), 0.3);
        assert_eq!(external(1.0, 0.9, 0.3), 0.9);
        // eq. 1: t_i = 0.2 · 0.5 from another node, plus c_{i,i} = 0.35
        assert!((activation(&[(0.2, 0.5), (1.0, 0.35)]) - 0.45).abs() < 1e-15);
        // eq. 2
        assert_eq!(winner([(0.1, true), (0.7, true), (0.9, false)]), Some(1));
        assert_eq!(winner([(0.5, true), (0.5, true)]), Some(0));
        assert_eq!(winner([(f64::NAN, true), (0.1, true)]), Some(1));
        assert_eq!(winner([(0.5, false)]), None);
    }

    #[test]
    fn the_paper_balances() {
        assert_eq!(Balance::TargetGuided.human_weight(), 0.15);
        assert_eq!(Balance::Balanced.human_weight(), 0.40);
        assert_eq!(Balance::HumanGuided.human_weight(), 0.75);
    }
}
