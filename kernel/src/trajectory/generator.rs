//! The receding-horizon generator: configuration, plan staging, the 200 Hz
//! step and the 1 kHz sample (design §6).

use super::plan::{DofConstraint, Plan, PlanError, Quantity};
use super::solve::{solve_knots, DofSolution, Knot};
use super::{DofState, Peaks};
use crate::config::{positive, ConfigError};
use tandem_hal::msg::PlannerMessage;

/// Knots of one DoF closer than this (s) to the previous knot or to now are
/// merged: the later one is kept (a knot closer than this to now is dropped;
/// the current state wins). Keeps every piece length ≥ 1 µs, so the solve
/// stays finite for near-coincident times.
pub const MIN_KNOT_GAP: f64 = 1e-6;

/// Geometric scan points of the stretch search in (1, max_factor].
pub const STRETCH_SCAN: u32 = 16;

/// Relative slack when comparing a peak with its limit.
const LIMIT_SLACK: f64 = 1e-12;

/// Velocity, acceleration and jerk limits of one DoF (each > 0, finite).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct DofLimits {
    /// max |x′|.
    pub velocity: f64,
    /// max |x″|.
    pub acceleration: f64,
    /// max |x‴|.
    pub jerk: f64,
}

/// What happens when a new plan's solution exceeds a limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LimitPolicy {
    /// Reject the plan ([`PlanError::LimitExceeded`]); the current plan continues.
    Reject,
    /// Multiply every constraint time by the smallest factor s ∈ (1,
    /// `max_factor`] for which the solution satisfies the limits. A scan of
    /// [`STRETCH_SCAN`] geometrically spaced factors finds the first feasible
    /// one (feasibility need not be monotone in s when the current state is
    /// moving: a longer plan lets the initial velocity carry further), then
    /// `max_iterations` bisection halvings narrow the bracket below it; the
    /// result is the feasible end. Values (positions, velocities,
    /// accelerations) are kept. If no scanned factor satisfies the limits
    /// (e.g. the current velocity already exceeds them), the plan is
    /// rejected. Worst case `STRETCH_SCAN + max_iterations + 1` solves with
    /// exact peaks (≈ 2–3 µs each for 6 DoF × 4 constraints).
    Stretch {
        /// Bisection iterations (1 … 64).
        max_iterations: u32,
        /// Largest factor tried (> 1).
        max_factor: f64,
    },
}

/// A validated generator configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeneratorConfig<const N: usize> {
    pub(super) max_horizon: f64,
    pub(super) limits: [DofLimits; N],
    pub(super) policy: LimitPolicy,
}

impl<const N: usize> GeneratorConfig<N> {
    /// Check and build a configuration: `max_horizon` (s) bounds the last
    /// constraint time of a plan; `limits` per DoF; `policy` on violation.
    pub fn new(
        max_horizon: f64,
        limits: [DofLimits; N],
        policy: LimitPolicy,
    ) -> Result<Self, ConfigError> {
        positive("trajectory.max_horizon", max_horizon)?;
        for l in &limits {
            positive("trajectory.limits.velocity", l.velocity)?;
            positive("trajectory.limits.acceleration", l.acceleration)?;
            positive("trajectory.limits.jerk", l.jerk)?;
        }
        if let LimitPolicy::Stretch {
            max_iterations,
            max_factor,
        } = policy
        {
            if !(1..=64).contains(&max_iterations) {
                return Err(ConfigError::new(
                    "trajectory.policy.max_iterations",
                    "must be in 1..=64",
                ));
            }
            if !(max_factor.is_finite() && max_factor > 1.0) {
                return Err(ConfigError::new(
                    "trajectory.policy.max_factor",
                    "must be finite and > 1",
                ));
            }
        }
        Ok(GeneratorConfig {
            max_horizon,
            limits,
            policy,
        })
    }
    /// The maximum horizon in s.
    pub fn max_horizon(&self) -> f64 {
        self.max_horizon
    }
    /// The limits per DoF.
    pub fn limits(&self) -> &[DofLimits; N] {
        &self.limits
    }
    /// The limit policy.
    pub fn policy(&self) -> LimitPolicy {
        self.policy
    }
}

/// What a step did with the staged plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlanEvent {
    /// No plan was staged; the current plan continues.
    None,
    /// The staged plan replaced the current one as given.
    Applied,
    /// The staged plan replaced the current one with its times multiplied by
    /// `factor` to satisfy the limits.
    Stretched {
        /// The time-scale factor (> 1).
        factor: f64,
    },
    /// The staged plan was rejected; the current plan continues.
    Rejected(PlanError),
}

/// The state of the motion after a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Knots lie ahead.
    Working,
    /// No knots ahead; some DoF is on its [stop](super::stop) from the state
    /// its last knot left (or a reset gave), toward rest within the limits.
    Stopping,
    /// No knots ahead; every DoF is at rest (holding).
    Finished,
}

/// The outcome of one [`Generator::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// What happened to a staged plan.
    pub plan: PlanEvent,
    /// The motion state after the step.
    pub motion: Motion,
}

/// The receding-horizon minimum-jerk generator for `N` DoFs and plans of up
/// to `C` constraints. Fixed size, no heap.
///
/// Time: the current solution is a function of its own time τ (τ = 0 where
/// it was solved); the generator keeps the τ of the last 200 Hz step, and
/// [`sample(dt)`](Self::sample) evaluates τ(last step) + dt. A step advances
/// it by 5 ms (computed as `base + steps · 5 ms`, no accumulation).
#[derive(Debug, Clone)]
pub struct Generator<const N: usize, const C: usize> {
    config: GeneratorConfig<N>,
    plan: Plan<N, C>,
    staged: Option<Plan<N, C>>,
    /// The current solution and a spare a new plan is solved into (so
    /// applying a plan copies nothing); `active` says which is current.
    solutions: [[DofSolution<C>; N]; 2],
    active: bool,
    factor: f64,
    base: f64,
    steps: u64,
}

/// Collect the knots of DoF `dof` from `plan`, merging those closer than
/// [`MIN_KNOT_GAP`].
fn gather<const N: usize, const C: usize>(
    plan: &Plan<N, C>,
    dof: usize,
    out: &mut [Knot; C],
) -> usize {
    let mut n = 0usize;
    let mut last_t = 0.0;
    for c in plan.constraints() {
        let knot = match c.dofs.get(dof) {
            Some(DofConstraint::Partial { position }) => Knot {
                time: c.time,
                state: DofState::at(*position),
                full: false,
            },
            Some(DofConstraint::Full(s)) => Knot {
                time: c.time,
                state: *s,
                full: true,
            },
            _ => continue,
        };
        if c.time - last_t < MIN_KNOT_GAP {
            if n == 0 {
                continue; // too close to now: the current state wins
            }
            if let Some(slot) = out.get_mut(n - 1) {
                *slot = knot; // the later knot replaces the earlier one
            }
        } else if let Some(slot) = out.get_mut(n) {
            *slot = knot;
            n += 1;
        }
        last_t = c.time;
    }
    n
}

/// Solve `plan` from `anchor` into `solution`. Err names the first DoF whose
/// solve was not finite.
fn solve_plan<const N: usize, const C: usize>(
    anchor: &[DofState; N],
    plan: &Plan<N, C>,
    limits: &[DofLimits; N],
    solution: &mut [DofSolution<C>; N],
) -> Result<(), PlanError> {
    let mut knots = [Knot::default(); C];
    // indexed (not a zip of three iterators, whose adapter keeps an
    // `unreachable!` the optimiser cannot remove: design §10)
    for dof in 0..N {
        let (Some(a), Some(sol), Some(lim)) =
            (anchor.get(dof), solution.get_mut(dof), limits.get(dof))
        else {
            continue;
        };
        let n = gather(plan, dof, &mut knots);
        let ks = knots.get_mut(..n).unwrap_or(&mut []);
        if !solve_knots::<C>(a, ks) {
            return Err(PlanError::NumericalFailure { dof });
        }
        sol.build(a, ks, lim);
        if !sol.is_finite() {
            return Err(PlanError::NumericalFailure { dof });
        }
    }
    Ok(())
}

fn peaks_of<const N: usize, const C: usize>(
    solution: &[DofSolution<C>; N],
    from: f64,
) -> [Peaks; N] {
    let mut out = [Peaks::default(); N];
    for (p, s) in out.iter_mut().zip(solution.iter()) {
        *p = s.peaks_from(from);
    }
    out
}

/// The first limit the solution exceeds, if any (Bernstein bounds first,
/// exact peaks where a bound exceeds its limit).
fn violation<const N: usize, const C: usize>(
    solution: &[DofSolution<C>; N],
    limits: &[DofLimits; N],
) -> Option<PlanError> {
    for (dof, (s, l)) in solution.iter().zip(limits.iter()).enumerate() {
        if let Some((quantity, peak)) = s.exceeds(l, LIMIT_SLACK) {
            let limit = match quantity {
                Quantity::Velocity => l.velocity,
                Quantity::Acceleration => l.acceleration,
                Quantity::Jerk => l.jerk,
            };
            return Some(PlanError::LimitExceeded {
                dof,
                quantity,
                peak,
                limit,
            });
        }
    }
    None
}

fn finite_or_zero(s: &DofState) -> DofState {
    let f = |x: f64| if x.is_finite() { x } else { 0.0 };
    DofState {
        position: f(s.position),
        velocity: f(s.velocity),
        acceleration: f(s.acceleration),
    }
}

impl<const N: usize, const C: usize> Generator<N, C> {
    /// The current solution.
    #[inline]
    fn current(&self) -> &[DofSolution<C>; N] {
        let [a, b] = &self.solutions;
        if self.active {
            b
        } else {
            a
        }
    }

    /// The current solution, mutable.
    fn current_mut(&mut self) -> &mut [DofSolution<C>; N] {
        let [a, b] = &mut self.solutions;
        if self.active {
            b
        } else {
            a
        }
    }

    /// The spare solution buffer.
    fn spare_mut(&mut self) -> &mut [DofSolution<C>; N] {
        let [a, b] = &mut self.solutions;
        if self.active {
            a
        } else {
            b
        }
    }

    /// A generator holding `state` (no plan; a moving state stops).
    pub fn new(config: GeneratorConfig<N>, state: [DofState; N]) -> Self {
        let mut g = Generator {
            config,
            plan: Plan::empty(),
            staged: None,
            solutions: [[DofSolution::hold(0.0); N]; 2],
            active: false,
            factor: 1.0,
            base: 0.0,
            steps: 0,
        };
        g.reset(state);
        g
    }

    /// τ of the last step.
    #[inline]
    fn origin(&self) -> f64 {
        self.base + self.steps as f64 * crate::SLOW_PERIOD_S
    }

    /// Drop the plan (and any staged one) and continue from `state`, the
    /// state at the last step instant (non-finite entries read as 0): a
    /// state at rest holds; a moving one stops within the limits on the
    /// time-optimal jerk-limited [stop](super::stop).
    pub fn reset(&mut self, state: [DofState; N]) {
        self.reset_at(state, 0.0);
    }

    /// As [`reset`](Self::reset), for `state` at `at` s after the last step
    /// (the 1 kHz instant it belongs to): `sample(at)` returns `state`.
    /// A non-finite `at` reads as 0.
    pub fn reset_at(&mut self, state: [DofState; N], at: f64) {
        self.plan = Plan::empty();
        self.staged = None;
        self.factor = 1.0;
        let limits = self.config.limits;
        for ((sol, s), lim) in self
            .current_mut()
            .iter_mut()
            .zip(state.iter())
            .zip(limits.iter())
        {
            *sol = DofSolution::stop_from(&finite_or_zero(s), lim);
        }
        self.base = if at.is_finite() { -at } else { 0.0 };
        self.steps = 0;
    }

    /// Stage `plan` for the next [`step`](Self::step) (a later call replaces
    /// an earlier staged plan). Rejected at once if a constraint lies beyond
    /// the maximum horizon; the limits are checked when it is applied.
    pub fn set_plan(&mut self, plan: Plan<N, C>) -> Result<(), PlanError> {
        self.check_horizon(&plan)?;
        self.staged = Some(plan);
        Ok(())
    }

    fn check_horizon(&self, plan: &Plan<N, C>) -> Result<(), PlanError> {
        match plan
            .constraints()
            .iter()
            .enumerate()
            .find(|(_, c)| c.time > self.config.max_horizon)
        {
            Some((index, c)) => Err(PlanError::HorizonTooLong {
                index,
                time: c.time,
                max: self.config.max_horizon,
            }),
            None => Ok(()),
        }
    }

    /// Decode, validate and stage the constraint set of a planner message
    /// in layout 1 or 2 (layout 3, an orientation plan, is
    /// [`PlanError::LayoutDisabled`] here: the orientation source decodes
    /// it). `Ok(false)` when the message carries no constraints (keep the
    /// plan).
    pub fn set_plan_message(&mut self, msg: &PlannerMessage) -> Result<bool, PlanError> {
        if msg.layout == tandem_hal::msg::plan_layout::ORIENTATION {
            return Err(PlanError::LayoutDisabled { code: msg.layout });
        }
        match Plan::from_message(msg)? {
            Some(plan) => self.set_plan(plan).map(|()| true),
            None => Ok(false),
        }
    }

    /// Apply `plan` now, from the current solution's state at `at` s after
    /// the last step, its times relative to that instant (checking the
    /// horizon and the limits as a step would; a staged plan stays staged).
    /// A plan that starts a motion: `reset_at(state, at)` then
    /// `apply_at(plan, at)` makes the trajectory start exactly at `state`.
    pub fn apply_at(&mut self, plan: Plan<N, C>, at: f64) -> PlanEvent {
        if let Err(e) = self.check_horizon(&plan) {
            return PlanEvent::Rejected(e);
        }
        let at = if at.is_finite() { at } else { 0.0 };
        let now = self.origin() + at;
        let anchor = self.anchor(now);
        let event = self.apply(&anchor, plan);
        if matches!(event, PlanEvent::Applied | PlanEvent::Stretched { .. }) {
            self.base = -at;
            self.steps = 0;
        }
        event
    }

    /// The state of every DoF at τ = `t`, finite (a non-finite value cannot
    /// come from a finite solution; the position is kept at rest if it
    /// ever does).
    fn anchor(&self, t: f64) -> [DofState; N] {
        let mut anchor = [DofState::default(); N];
        for (a, s) in anchor.iter_mut().zip(self.current().iter()) {
            let next = s.state_at(t);
            *a = if next.is_finite() {
                next
            } else {
                DofState::at(finite_or_zero(&s.state_at(0.0)).position)
            };
        }
        anchor
    }

    /// The 200 Hz update: advance 5 ms along the current solution (which,
    /// by Bellman's principle, is what re-solving from its own state would
    /// give) and apply a staged plan from the state there (checking the
    /// limits).
    pub fn step(&mut self) -> StepReport {
        self.steps = self.steps.wrapping_add(1);
        self.plan.shift(crate::SLOW_PERIOD_S, 0.0);
        let now = self.origin();
        for sol in self.current_mut().iter_mut() {
            sol.advance_to(now);
        }
        let event = match self.staged.take() {
            Some(plan) => {
                let anchor = self.anchor(now);
                let e = self.apply(&anchor, plan);
                if matches!(e, PlanEvent::Applied | PlanEvent::Stretched { .. }) {
                    self.base = 0.0;
                    self.steps = 0;
                }
                e
            }
            None => PlanEvent::None,
        };
        StepReport {
            plan: event,
            motion: self.motion(),
        }
    }

    /// Where the motion stands at the last step.
    pub fn motion(&self) -> Motion {
        let now = self.origin();
        if self.current().iter().any(|s| s.end_time() > now) {
            Motion::Working
        } else if self.current().iter().any(|s| s.rest_time() > now) {
            Motion::Stopping
        } else {
            Motion::Finished
        }
    }

    /// Try to make `plan` current from `anchor` (the state now).
    fn apply(&mut self, anchor: &[DofState; N], plan: Plan<N, C>) -> PlanEvent {
        let limits = self.config.limits;
        let policy = self.config.policy;
        let spare = self.spare_mut();
        if let Err(e) = solve_plan(anchor, &plan, &limits, spare) {
            return PlanEvent::Rejected(e);
        }
        let Some(first) = violation(spare, &limits) else {
            self.accept(plan, 1.0);
            return PlanEvent::Applied;
        };
        let LimitPolicy::Stretch {
            max_iterations,
            max_factor,
        } = policy
        else {
            return PlanEvent::Rejected(first);
        };
        // feasible(s): solve the plan stretched by s into the spare
        // solution, check the limits. Only the factor is kept between
        // trials (no copy of a solution on the stack); the accepted factor
        // is solved once more at the end.
        let feasible = |s: f64, out: &mut [DofSolution<C>; N]| -> Result<(), PlanError> {
            solve_plan(anchor, &plan.scaled(s), &limits, out)?;
            match violation(out, &limits) {
                None => Ok(()),
                Some(e) => Err(e),
            }
        };
        // Feasibility is not monotone in the factor when the current state
        // is moving (a longer plan lets the initial velocity carry further),
        // so first scan geometrically for the first feasible factor, then
        // bisect the bracket below it.
        let ratio = libm::pow(max_factor, 1.0 / f64::from(STRETCH_SCAN));
        let mut lo = 1.0;
        let mut found = None;
        let mut last_err = first;
        let mut s = 1.0;
        for i in 1..=STRETCH_SCAN {
            s = if i == STRETCH_SCAN {
                max_factor
            } else {
                s * ratio
            };
            match feasible(s, spare) {
                Ok(()) => {
                    found = Some(s);
                    break;
                }
                Err(e) => {
                    last_err = e;
                    lo = s;
                }
            }
        }
        let Some(mut hi) = found else {
            return PlanEvent::Rejected(last_err);
        };
        for _ in 0..max_iterations {
            let mid = 0.5 * (lo + hi);
            match feasible(mid, spare) {
                Ok(()) => hi = mid,
                Err(_) => lo = mid,
            }
        }
        if let Err(e) = feasible(hi, spare) {
            return PlanEvent::Rejected(e); // cannot happen: `hi` passed before
        }
        self.accept(plan.scaled(hi), hi);
        PlanEvent::Stretched { factor: hi }
    }

    /// Make the spare solution current, with its plan and stretch factor.
    fn accept(&mut self, plan: Plan<N, C>, factor: f64) {
        self.active = !self.active;
        self.plan = plan;
        self.factor = factor;
    }

    /// Position, velocity and acceleration of every DoF at `dt` s after the
    /// last step (the 1 kHz sample; `dt` is clamped to ≥ 0, NaN reads as 0).
    #[inline]
    pub fn sample(&self, dt: f64) -> [DofState; N] {
        let t = self.sample_time(dt);
        let mut out = [DofState::default(); N];
        for (o, s) in out.iter_mut().zip(self.current().iter()) {
            *o = s.state_at(t);
        }
        out
    }

    #[inline]
    fn sample_time(&self, dt: f64) -> f64 {
        let t = self.origin() + if dt > 0.0 { dt } else { 0.0 };
        if t > 0.0 {
            t
        } else {
            0.0
        }
    }

    /// Jerk of every DoF at `dt` s after the last step.
    pub fn jerk(&self, dt: f64) -> [f64; N] {
        let t = self.sample_time(dt);
        let mut out = [0.0; N];
        for (o, s) in out.iter_mut().zip(self.current().iter()) {
            *o = s.derivatives_at(t).jerk;
        }
        out
    }

    /// Peak |v|, |a|, |jerk| per DoF of the solution as of the last applied
    /// plan (or reset), from that moment on, the stop after the last knot
    /// included (computed exactly on each call; a few µs). The receding
    /// horizon follows the same trajectory, so these bound the rest of it.
    pub fn peaks(&self) -> [Peaks; N] {
        peaks_of(self.current(), 0.0)
    }

    /// Peak |v|, |a|, |jerk| per DoF of the current solution from the last
    /// step on, the stop included (recomputed; a few µs).
    pub fn measure_peaks(&self) -> [Peaks; N] {
        peaks_of(self.current(), self.origin())
    }

    /// The current constraint set, times relative to the last step
    /// (constraints already passed are dropped).
    pub fn plan(&self) -> &Plan<N, C> {
        &self.plan
    }

    /// Constraints of the current plan still ahead of the last step.
    pub fn constraints_ahead(&self) -> usize {
        self.plan.len()
    }

    /// True when a plan is staged for the next step.
    pub fn has_staged_plan(&self) -> bool {
        self.staged.is_some()
    }

    /// The time-scale factor applied to the current plan (1 unless stretched).
    pub fn stretch_factor(&self) -> f64 {
        self.factor
    }

    /// The current solution of DoF `dof`, in its own time τ (see
    /// [`solution_time`](Self::solution_time)).
    pub fn solution(&self, dof: usize) -> Option<&DofSolution<C>> {
        self.current().get(dof)
    }

    /// τ of the solution at `dt` s after the last step.
    pub fn solution_time(&self, dt: f64) -> f64 {
        self.sample_time(dt)
    }

    /// Time from the last step until every DoF is at rest for good (the end
    /// of the last knot's stop), s; 0 when at rest.
    pub fn time_to_rest(&self) -> f64 {
        let now = self.origin();
        let end = self
            .current()
            .iter()
            .map(DofSolution::rest_time)
            .fold(0.0, f64::max);
        if end > now {
            end - now
        } else {
            0.0
        }
    }

    /// The configuration.
    pub fn config(&self) -> &GeneratorConfig<N> {
        &self.config
    }
}
