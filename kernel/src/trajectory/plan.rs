//! A validated constraint set: what the planner asks of the trajectory.
//!
//! A [`Plan`] holds up to `C` [`Constraint`]s, each a time t_k (s, relative to
//! the moment the generator applies the plan) and, per DoF, a
//! [`DofConstraint`]: free (no knot for that DoF at t_k), partial (position
//! only) or full (position, velocity, acceleration) — design §6, seed 002 §V.
//! A plan that exists is structurally valid: times finite, > 0 and strictly
//! increasing, values finite, at most `C` constraints. The horizon and the
//! limits are checked by the [`Generator`](super::Generator), which knows its
//! configuration and the current state.

use super::DofState;
use tandem_hal::msg::{constraint_kind, PlannerMessage};

/// What one constraint fixes for one DoF.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum DofConstraint {
    /// Not constrained at this time: this DoF has no knot here.
    #[default]
    Free,
    /// Position only; velocity and acceleration are chosen by the optimum
    /// (the trajectory is C⁴ through this knot).
    Partial {
        /// Position.
        position: f64,
    },
    /// Position, velocity and acceleration.
    Full(DofState),
}

impl DofConstraint {
    fn is_finite(&self) -> bool {
        match self {
            DofConstraint::Free => true,
            DofConstraint::Partial { position } => position.is_finite(),
            DofConstraint::Full(s) => s.is_finite(),
        }
    }
}

/// One constraint: a time and what it fixes per DoF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constraint<const N: usize> {
    /// Time in s, relative to the moment the plan is applied (> 0).
    pub time: f64,
    /// Per DoF: what is fixed at `time`.
    pub dofs: [DofConstraint; N],
}

impl<const N: usize> Constraint<N> {
    /// A constraint at `time` with every DoF free.
    pub const fn free(time: f64) -> Self {
        Constraint {
            time,
            dofs: [DofConstraint::Free; N],
        }
    }
    /// A full constraint on every DoF at `time`.
    pub fn full(time: f64, states: [DofState; N]) -> Self {
        Constraint {
            time,
            dofs: states.map(DofConstraint::Full),
        }
    }
    /// A partial (position-only) constraint on every DoF at `time`.
    pub fn partial(time: f64, positions: [f64; N]) -> Self {
        Constraint {
            time,
            dofs: positions.map(|position| DofConstraint::Partial { position }),
        }
    }
}

/// Which limit a [`PlanError::LimitExceeded`] refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Quantity {
    /// |x′|.
    Velocity,
    /// |x″|.
    Acceleration,
    /// |x‴|.
    Jerk,
}

impl Quantity {
    /// A short, stable name.
    pub const fn name(self) -> &'static str {
        match self {
            Quantity::Velocity => "velocity",
            Quantity::Acceleration => "acceleration",
            Quantity::Jerk => "jerk",
        }
    }
}

/// Why a plan was rejected. The current plan continues in every case.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PlanError {
    /// More constraints than the capacity.
    TooManyConstraints {
        /// Constraints offered.
        count: usize,
        /// Capacity `C` (or the message's capacity).
        capacity: usize,
    },
    /// A constraint time is NaN or infinite.
    NonFiniteTime {
        /// Index of the constraint.
        index: usize,
    },
    /// A constraint time is ≤ 0 (at or before now).
    PastTime {
        /// Index of the constraint.
        index: usize,
        /// Its time.
        time: f64,
    },
    /// A constraint time is not after the previous one.
    NonIncreasingTime {
        /// Index of the constraint.
        index: usize,
        /// Its time.
        time: f64,
        /// The previous constraint's time.
        previous: f64,
    },
    /// A position, velocity or acceleration is NaN or infinite.
    NonFiniteValue {
        /// Index of the constraint.
        index: usize,
        /// The DoF.
        dof: usize,
    },
    /// A planner message carries an unknown constraint kind code.
    UnknownKind {
        /// Index of the constraint.
        index: usize,
        /// The DoF.
        dof: usize,
        /// The code.
        code: u8,
    },
    /// A planner message constrains a DoF the generator does not have.
    DofOutOfRange {
        /// Index of the constraint.
        index: usize,
        /// The DoF.
        dof: usize,
    },
    /// A constraint lies beyond the configured maximum horizon.
    HorizonTooLong {
        /// Index of the constraint.
        index: usize,
        /// Its time.
        time: f64,
        /// The maximum horizon.
        max: f64,
    },
    /// The solution exceeds a limit (policy `Reject`, or `Stretch` that could
    /// not satisfy it within its maximum factor).
    LimitExceeded {
        /// The DoF.
        dof: usize,
        /// Which limit.
        quantity: Quantity,
        /// The solution's peak (at the largest factor tried).
        peak: f64,
        /// The limit.
        limit: f64,
    },
    /// The solve produced a non-finite value (only for extreme inputs, e.g.
    /// huge values over microsecond intervals).
    NumericalFailure {
        /// The DoF.
        dof: usize,
    },
    /// A planner message names an unknown plan layout code.
    UnknownLayout {
        /// The code.
        code: u8,
    },
    /// A planner message's DoF count is outside its layout's range (layout
    /// 1: 0; layout 2: 1..=8; layout 3: 3).
    DofCount {
        /// The layout code.
        layout: u8,
        /// The DoF count.
        n_dofs: u8,
    },
    /// A planner message sets a DoF beyond its DoF count (a kind code or a
    /// value not zero).
    UnusedDofSet {
        /// Index of the constraint.
        index: usize,
        /// The DoF.
        dof: usize,
    },
    /// A known plan layout the receiver does not run: layout 3, the
    /// orientation plan, on a kernel without the orientation stage (a
    /// gantry, or `orientation.enabled = false`), or given to the
    /// task-space source or a generator's `set_plan_message` (only the
    /// orientation source takes it); or layout 1 or 2 given to the
    /// orientation source.
    LayoutDisabled {
        /// The layout code.
        code: u8,
    },
}

impl core::fmt::Display for PlanError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            PlanError::TooManyConstraints { count, capacity } => {
                write!(f, "too many constraints: {count} > capacity {capacity}")
            }
            PlanError::NonFiniteTime { index } => write!(f, "constraint {index}: non-finite time"),
            PlanError::PastTime { index, time } => {
                write!(f, "constraint {index}: time {time} s is not after now")
            }
            PlanError::NonIncreasingTime {
                index,
                time,
                previous,
            } => {
                write!(
                    f,
                    "constraint {index}: time {time} s is not after the previous {previous} s"
                )
            }
            PlanError::NonFiniteValue { index, dof } => {
                write!(f, "constraint {index}, dof {dof}: non-finite value")
            }
            PlanError::UnknownKind { index, dof, code } => {
                write!(
                    f,
                    "constraint {index}, dof {dof}: unknown constraint kind {code}"
                )
            }
            PlanError::DofOutOfRange { index, dof } => {
                write!(
                    f,
                    "constraint {index}: dof {dof} is beyond the generator's DoFs"
                )
            }
            PlanError::UnknownLayout { code } => write!(f, "unknown plan layout {code}"),
            PlanError::LayoutDisabled { code } => {
                write!(f, "plan layout {code} is not run here")
            }
            PlanError::DofCount { layout, n_dofs } => {
                write!(f, "plan layout {layout}: DoF count {n_dofs} out of range")
            }
            PlanError::UnusedDofSet { index, dof } => {
                write!(
                    f,
                    "constraint {index}, dof {dof}: set beyond the plan's DoF count"
                )
            }
            PlanError::HorizonTooLong { index, time, max } => {
                write!(
                    f,
                    "constraint {index}: time {time} s beyond the maximum horizon {max} s"
                )
            }
            PlanError::LimitExceeded {
                dof,
                quantity,
                peak,
                limit,
            } => {
                write!(
                    f,
                    "dof {dof}: peak {} {peak} exceeds the limit {limit}",
                    quantity.name()
                )
            }
            PlanError::NumericalFailure { dof } => {
                write!(f, "dof {dof}: the solve produced a non-finite value")
            }
        }
    }
}

/// A structurally valid constraint set of at most `C` constraints over `N`
/// DoFs. An empty plan means: no constraints (hold / stop from the current
/// state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan<const N: usize, const C: usize> {
    constraints: [Constraint<N>; C],
    len: usize,
}

impl<const N: usize, const C: usize> Default for Plan<N, C> {
    fn default() -> Self {
        Self::empty()
    }
}

impl<const N: usize, const C: usize> Plan<N, C> {
    /// The plan with no constraints.
    pub const fn empty() -> Self {
        Plan {
            constraints: [Constraint::free(0.0); C],
            len: 0,
        }
    }

    /// Validate `constraints` into a plan.
    pub fn new(constraints: &[Constraint<N>]) -> Result<Self, PlanError> {
        let mut plan = Self::empty();
        if constraints.len() > C {
            return Err(PlanError::TooManyConstraints {
                count: constraints.len(),
                capacity: C,
            });
        }
        for c in constraints {
            plan.push(*c)?;
        }
        Ok(plan)
    }

    /// Append one constraint, validating it against the last one.
    fn push(&mut self, c: Constraint<N>) -> Result<(), PlanError> {
        let index = self.len;
        if !c.time.is_finite() {
            return Err(PlanError::NonFiniteTime { index });
        }
        if c.time <= 0.0 {
            return Err(PlanError::PastTime {
                index,
                time: c.time,
            });
        }
        if let Some(prev) = self.constraints().last() {
            if c.time <= prev.time {
                return Err(PlanError::NonIncreasingTime {
                    index,
                    time: c.time,
                    previous: prev.time,
                });
            }
        }
        if let Some(dof) = c.dofs.iter().position(|d| !d.is_finite()) {
            return Err(PlanError::NonFiniteValue { index, dof });
        }
        let slot = self
            .constraints
            .get_mut(index)
            .ok_or(PlanError::TooManyConstraints {
                count: index + 1,
                capacity: C,
            })?;
        *slot = c;
        self.len += 1;
        Ok(())
    }

    /// Decode and validate the constraint set of a planner message, in
    /// any layout (`tandem_hal::msg::plan_layout`; the caller routes the
    /// layout to its source).
    ///
    /// `Ok(None)` when the message carries no constraints (`n_constraints ==
    /// 0`: keep the current plan). DoF `d` of the message is DoF `d` of the
    /// plan; DoFs beyond `N` must be free; entries beyond the message's DoF
    /// count (layout 1: 4, layout 3: 3) must be free and zero; `n_dofs` 0
    /// in layout 1, 1..=8 in layout 2, 3 in layout 3; at most the layout's
    /// capacity (layouts 1 and 3: 8, layout 2: 16) and `C` constraints.
    pub fn from_message(msg: &PlannerMessage) -> Result<Option<Self>, PlanError> {
        let (Some(dofs), Some(capacity)) = (msg.dofs(), msg.capacity()) else {
            return Err(PlanError::UnknownLayout { code: msg.layout });
        };
        let dofs_ok = match msg.layout {
            tandem_hal::msg::plan_layout::TASK => msg.n_dofs == 0,
            tandem_hal::msg::plan_layout::ORIENTATION => {
                usize::from(msg.n_dofs) == tandem_hal::msg::ORIENTATION_PLAN_DOFS
            }
            _ => (1..=tandem_hal::msg::MAX_PLAN_DOFS).contains(&dofs),
        };
        if !dofs_ok {
            return Err(PlanError::DofCount {
                layout: msg.layout,
                n_dofs: msg.n_dofs,
            });
        }
        let n = usize::from(msg.n_constraints);
        if n == 0 {
            return Ok(None);
        }
        let capacity = capacity.min(msg.constraints.len());
        if n > capacity || n > C {
            return Err(PlanError::TooManyConstraints {
                count: n,
                capacity: C.min(capacity),
            });
        }
        let mut plan = Self::empty();
        for (index, mc) in msg.constraints.iter().take(n).enumerate() {
            let mut c = Constraint::<N>::free(mc.time);
            for dof in 0..mc.kind.len() {
                let code = mc.kind.get(dof).copied().unwrap_or(constraint_kind::FREE);
                let p = mc.position.get(dof).copied().unwrap_or(0.0);
                let v = mc.velocity.get(dof).copied().unwrap_or(0.0);
                let a = mc.acceleration.get(dof).copied().unwrap_or(0.0);
                if dof >= dofs {
                    if code != constraint_kind::FREE || p != 0.0 || v != 0.0 || a != 0.0 {
                        return Err(PlanError::UnusedDofSet { index, dof });
                    }
                    continue;
                }
                let dc = match code {
                    constraint_kind::FREE => DofConstraint::Free,
                    constraint_kind::PARTIAL => DofConstraint::Partial { position: p },
                    constraint_kind::FULL => DofConstraint::Full(DofState {
                        position: p,
                        velocity: v,
                        acceleration: a,
                    }),
                    _ => return Err(PlanError::UnknownKind { index, dof, code }),
                };
                match c.dofs.get_mut(dof) {
                    Some(slot) => *slot = dc,
                    None if dc == DofConstraint::Free => {}
                    None => return Err(PlanError::DofOutOfRange { index, dof }),
                }
            }
            plan.push(c)?;
        }
        Ok(Some(plan))
    }

    /// The constraints, in time order.
    pub fn constraints(&self) -> &[Constraint<N>] {
        self.constraints.get(..self.len).unwrap_or(&[])
    }

    /// Number of constraints.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the plan has no constraints.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Time of the last constraint (0 for an empty plan).
    pub fn last_time(&self) -> f64 {
        self.constraints().last().map_or(0.0, |c| c.time)
    }

    /// Shift every time back by `dt` and drop constraints at or before
    /// `keep_after` (receding horizon).
    pub(crate) fn shift(&mut self, dt: f64, keep_after: f64) {
        let mut kept = 0usize;
        for i in 0..self.len {
            let Some(c) = self.constraints.get(i).copied() else {
                break;
            };
            let t = c.time - dt;
            if t > keep_after {
                if let Some(slot) = self.constraints.get_mut(kept) {
                    *slot = Constraint { time: t, ..c };
                    kept += 1;
                }
            }
        }
        self.len = kept;
    }

    /// The same plan with every time multiplied by `factor` (> 0).
    pub(crate) fn scaled(&self, factor: f64) -> Self {
        let mut out = *self;
        for c in out.constraints.iter_mut().take(out.len) {
            c.time *= factor;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_hal::msg::PlanConstraint;

    fn partial(t: f64, p: f64) -> Constraint<2> {
        Constraint {
            time: t,
            dofs: [DofConstraint::Partial { position: p }, DofConstraint::Free],
        }
    }

    #[test]
    fn rejects_each_structural_fault() {
        assert_eq!(
            Plan::<2, 2>::new(&[partial(1.0, 0.0), partial(2.0, 0.0), partial(3.0, 0.0)]),
            Err(PlanError::TooManyConstraints {
                count: 3,
                capacity: 2
            })
        );
        assert_eq!(
            Plan::<2, 4>::new(&[partial(f64::NAN, 0.0)]),
            Err(PlanError::NonFiniteTime { index: 0 })
        );
        assert_eq!(
            Plan::<2, 4>::new(&[partial(1.0, 0.0), partial(f64::INFINITY, 0.0)]),
            Err(PlanError::NonFiniteTime { index: 1 })
        );
        assert_eq!(
            Plan::<2, 4>::new(&[partial(0.0, 0.0)]),
            Err(PlanError::PastTime {
                index: 0,
                time: 0.0
            })
        );
        assert_eq!(
            Plan::<2, 4>::new(&[partial(-1.0, 0.0)]),
            Err(PlanError::PastTime {
                index: 0,
                time: -1.0
            })
        );
        assert_eq!(
            Plan::<2, 4>::new(&[partial(1.0, 0.0), partial(1.0, 0.0)]),
            Err(PlanError::NonIncreasingTime {
                index: 1,
                time: 1.0,
                previous: 1.0
            })
        );
        assert_eq!(
            Plan::<2, 4>::new(&[partial(1.0, 0.0), partial(0.5, 0.0)]),
            Err(PlanError::NonIncreasingTime {
                index: 1,
                time: 0.5,
                previous: 1.0
            })
        );
        assert_eq!(
            Plan::<2, 4>::new(&[partial(1.0, f64::NAN)]),
            Err(PlanError::NonFiniteValue { index: 0, dof: 0 })
        );
        let full_bad = Constraint {
            time: 1.0,
            dofs: [
                DofConstraint::Free,
                DofConstraint::Full(DofState {
                    position: 0.0,
                    velocity: 0.0,
                    acceleration: f64::NEG_INFINITY,
                }),
            ],
        };
        assert_eq!(
            Plan::<2, 4>::new(&[full_bad]),
            Err(PlanError::NonFiniteValue { index: 0, dof: 1 })
        );
        assert!(Plan::<2, 4>::new(&[]).is_ok_and(|p| p.is_empty()));
    }

    fn message() -> PlannerMessage {
        let mut m = PlannerMessage {
            n_constraints: 2,
            ..PlannerMessage::default()
        };
        m.constraints[0] = PlanConstraint {
            time: 0.5,
            kind: [
                constraint_kind::PARTIAL,
                constraint_kind::FREE,
                constraint_kind::FULL,
                constraint_kind::FREE,
                0,
                0,
                0,
                0,
            ],
            position: [1.0, 2.0, 3.0, 4.0, 0.0, 0.0, 0.0, 0.0],
            velocity: [0.1, 0.2, 0.3, 0.4, 0.0, 0.0, 0.0, 0.0],
            acceleration: [0.01, 0.02, 0.03, 0.04, 0.0, 0.0, 0.0, 0.0],
        };
        m.constraints[1] = PlanConstraint {
            time: 1.0,
            kind: [
                constraint_kind::FULL,
                constraint_kind::FULL,
                constraint_kind::FULL,
                constraint_kind::FULL,
                0,
                0,
                0,
                0,
            ],
            ..Default::default()
        };
        m
    }

    #[test]
    fn layout_2_carries_more_dofs_and_constraints() {
        use tandem_hal::msg::{plan_layout, PLAN_CAPACITY};
        let mut m = PlannerMessage {
            layout: plan_layout::DOFS,
            n_dofs: 8,
            n_constraints: PLAN_CAPACITY as u8,
            ..PlannerMessage::default()
        };
        for (i, c) in m.constraints.iter_mut().enumerate() {
            c.time = 0.1 * (i + 1) as f64;
            c.kind = [constraint_kind::PARTIAL; 8];
            c.position = [i as f64; 8];
        }
        let p = Plan::<8, 16>::from_message(&m).unwrap().unwrap();
        assert_eq!(p.len(), 16);
        assert_eq!(
            p.constraints()[15].dofs[7],
            DofConstraint::Partial { position: 15.0 }
        );
        // the same 16 constraints overflow layout 1 and the 4-axis generator
        assert_eq!(
            Plan::<4, 8>::from_message(&m),
            Err(PlanError::TooManyConstraints {
                count: 16,
                capacity: 8
            })
        );
        // a DoF count of 3: DoF 3 set is refused
        m.n_dofs = 3;
        assert_eq!(
            Plan::<8, 16>::from_message(&m),
            Err(PlanError::UnusedDofSet { index: 0, dof: 3 })
        );
        for n_dofs in [0, 9] {
            m.n_dofs = n_dofs;
            assert_eq!(
                Plan::<8, 16>::from_message(&m),
                Err(PlanError::DofCount { layout: 2, n_dofs })
            );
        }
        // layout 3 (orientation) takes exactly 3 DoFs
        m.layout = 3;
        assert_eq!(
            Plan::<8, 16>::from_message(&m),
            Err(PlanError::DofCount {
                layout: 3,
                n_dofs: 9
            })
        );
        m.layout = 4;
        assert_eq!(
            Plan::<8, 16>::from_message(&m),
            Err(PlanError::UnknownLayout { code: 4 })
        );
        // layout 1: n_dofs must be 0, entries beyond 4 zero, at most 8
        let mut l1 = message();
        l1.n_dofs = 4;
        assert_eq!(
            Plan::<4, 8>::from_message(&l1),
            Err(PlanError::DofCount {
                layout: 1,
                n_dofs: 4
            })
        );
        let mut l1 = message();
        l1.constraints[1].position[5] = 1.0;
        assert_eq!(
            Plan::<4, 8>::from_message(&l1),
            Err(PlanError::UnusedDofSet { index: 1, dof: 5 })
        );
        let mut l1 = message();
        l1.n_constraints = 9;
        assert!(matches!(
            Plan::<8, 16>::from_message(&l1),
            Err(PlanError::TooManyConstraints { count: 9, .. })
        ));
    }

    #[test]
    fn decodes_planner_message() {
        let plan = Plan::<4, 4>::from_message(&message()).unwrap().unwrap();
        assert_eq!(plan.len(), 2);
        let c = plan.constraints()[0];
        assert_eq!(c.time, 0.5);
        assert_eq!(c.dofs[0], DofConstraint::Partial { position: 1.0 });
        assert_eq!(c.dofs[1], DofConstraint::Free);
        assert_eq!(
            c.dofs[2],
            DofConstraint::Full(DofState {
                position: 3.0,
                velocity: 0.3,
                acceleration: 0.03
            })
        );
        let mut empty = message();
        empty.n_constraints = 0;
        assert_eq!(Plan::<4, 4>::from_message(&empty), Ok(None));
    }

    #[test]
    fn message_rejections() {
        let mut m = message();
        m.constraints[1].kind[3] = 7;
        assert_eq!(
            Plan::<4, 4>::from_message(&m),
            Err(PlanError::UnknownKind {
                index: 1,
                dof: 3,
                code: 7
            })
        );
        // 3 DoFs: axis 3 must be free, but constraint 1 is full there
        assert_eq!(
            Plan::<3, 4>::from_message(&message()),
            Err(PlanError::DofOutOfRange { index: 1, dof: 3 })
        );
        assert_eq!(
            Plan::<4, 1>::from_message(&message()),
            Err(PlanError::TooManyConstraints {
                count: 2,
                capacity: 1
            })
        );
        let mut m = message();
        m.n_constraints = 9;
        assert!(matches!(
            Plan::<4, 16>::from_message(&m),
            Err(PlanError::TooManyConstraints { count: 9, .. })
        ));
        let mut m = message();
        m.constraints[1].time = 0.5;
        assert!(matches!(
            Plan::<4, 4>::from_message(&m),
            Err(PlanError::NonIncreasingTime { index: 1, .. })
        ));
        let mut m = message();
        m.constraints[0].position[2] = f64::NAN;
        assert_eq!(
            Plan::<4, 4>::from_message(&m),
            Err(PlanError::NonFiniteValue { index: 0, dof: 2 })
        );
        // a NaN in a free DoF's slot is ignored
        let mut m = message();
        m.constraints[0].position[1] = f64::NAN;
        assert!(Plan::<4, 4>::from_message(&m).is_ok());
    }

    #[test]
    fn shift_drops_passed_constraints() {
        let mut p =
            Plan::<2, 4>::new(&[partial(0.004, 1.0), partial(0.005, 2.0), partial(0.1, 3.0)])
                .unwrap();
        p.shift(0.005, 0.0);
        assert_eq!(p.len(), 1);
        assert!((p.constraints()[0].time - 0.095).abs() < 1e-15);
    }
}
