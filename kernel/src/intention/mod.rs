//! Operator intention from physical guidance (seed 003, § "Operator
//! intention estimation"; design §12): an LSTM classifies the partner's
//! guidance against one candidate trajectory ([`lstm`]), and the sequence
//! rule turns its per-step probabilities into a class that one noisy step
//! cannot flip ([`sequence`]). The score s_h(i) of candidate i, which the
//! contention's human-based influence uses (seed 003 eq. 5), is
//! [`human_score`].

pub mod lstm;
pub mod sequence;

pub use lstm::{Class, Network, Snapshot, State, TableError, CLASSES, INPUTS, MAX_HIDDEN};

/// The shipped intention network (TDLS v1, trained by `tools/intention` on
/// the simulated partner's guidance; docs/intention.md), in flash. Check it
/// with [`Network::from_bytes`] before use.
pub const DEFAULT_TABLE: &[u8] = include_bytes!("../../data/intention-default.tdls");
pub use sequence::{SequenceRule, SequenceState};

/// s_h(i) ∈ [0, 1]: how likely the partner drives the robot to candidate
/// i's target. The probability that they keep the target (Concorde plus
/// Deviation Concorde) once the sequence rule assigns one of those two
/// classes, else 0: before a class is assigned the guidance is not yet
/// taken into account (seed 003 Fig. 4: s_h stays below λ for the first
/// ~40 steps).
pub fn human_score(y: &[f64; CLASSES], class: Option<Class>) -> f64 {
    match class {
        Some(c) if c.keeps_target() => {
            let p = y.get(Class::Concorde.index()).copied().unwrap_or(0.0)
                + y.get(Class::DeviationConcorde.index())
                    .copied()
                    .unwrap_or(0.0);
            p.clamp(0.0, 1.0)
        }
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_network_passes_its_checks() {
        let n = Network::from_bytes(DEFAULT_TABLE).unwrap();
        assert!(n.hidden() >= 1);
    }

    #[test]
    fn the_score_counts_only_an_assigned_class_that_keeps_the_target() {
        let y = [0.6, 0.3, 0.05, 0.05];
        assert_eq!(human_score(&y, None), 0.0);
        assert_eq!(human_score(&y, Some(Class::Opposite)), 0.0);
        assert!((human_score(&y, Some(Class::Concorde)) - 0.9).abs() < 1e-15);
        assert!((human_score(&y, Some(Class::DeviationConcorde)) - 0.9).abs() < 1e-15);
    }
}
