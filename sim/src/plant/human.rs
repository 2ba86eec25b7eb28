//! The human partner model.
//!
//! The partner holds the other end of the carried object (or the robot's
//! handle) and means to move it somewhere. Four parts, all set in the
//! scenario file's `[human]` table:
//!
//! 1. **Intended path** — what the partner means to do ([`Intent`]): hold
//!    still (`idle`), let go (`absent`), push a constant force
//!    (`constant-force`), follow timed waypoints joined by minimum-jerk
//!    segments (`path`: the partner keeps his own timetable), or visit goals
//!    in turn (`goals`: a move of `move_time` s to each goal, started when
//!    the previous goal has been reached — the object within `tolerance` m
//!    and slower than `reach_speed` m/s — and the partner has paused
//!    `dwell` s there; a task like tapping, where
//!    the partner waits for the work and not for the clock). The reference
//!    on the current move is `x_h(t) = a + s(τ) (b − a)` with the
//!    minimum-jerk progress `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, `τ = (t − t_0)/T`.
//! 2. **Own compliance** — the arm is a spring–damper around the reference:
//!
//!    ```text
//!    f_h = K_h (r(t) + s(t) − x) + D_h (ṙ(t) + ṡ(t) − ẋ) + n(t),   ‖f_h‖ ≤ F_max
//!    ```
//!
//!    with `x, ẋ` the object's actual state — so the partner feels a robot
//!    that lags (pulls it along) or pulls elsewhere (resists it) — `K_h`
//!    `stiffness`, `D_h` `damping`, `F_max` `max_force`.
//! 3. **Reaction to the robot** — `r(t)` is the intended reference `x_h(t)`
//!    adjusted by what the robot does. A partner whose robot goes where he
//!    wants lets it lead: with `yield_to_lead = y ∈ [0, 1]`, when the object
//!    is *ahead* of `x_h` along the current move `a → b` (unit `u`, length
//!    `L`; along-track positions `p_h = (x_h − a)·u`, `p = (x − a)·u`,
//!    velocities `w_h`, `w`), the reference's along-track state becomes
//!
//!    ```text
//!    p_r = p_h + y (min(p, L) − p_h),   w_r = w_h + y (w̃ − w_h)      (p > p_h)
//!    ```
//!
//!    (`w̃ = w` while `p < L`, 0 once `min(p, L)` has clamped at the end)
//!
//!    and stays `p_h, w_h` otherwise; across the track the reference stays
//!    on the line, so the partner always corrects a sideways deviation and
//!    always pulls a robot that lags or heads elsewhere. `y = 0` (default)
//!    is a partner who insists stiffly on his own timing (pushing on top
//!    of a robot that already goes his way, and braking one that is
//!    early); `y = 1` lets a robot that goes his way lead completely. While
//!    a `goals` partner pauses at a goal the current move is already the
//!    next one (not started yet, `p_h = 0`), so a proactive robot that moves
//!    on toward the goal the partner wants next is followed, not held back.
//! 4. **Tremor and shake** — `n(t)`, physiological tremor, a sinusoid of
//!    `tremor_amplitude` N at `tremor_frequency` Hz (8–12 Hz typical) on x
//!    (0.7 of it on y); `s(t)`, an optional shake of the hands (`[human.shake]`:
//!    a lateral oscillation of `amplitude` m at `frequency` Hz from `start`
//!    for `duration` s in the xy direction `direction` rad — seed 000's
//!    false-positive experiment).
//!
//! The plant calls [`Human::observe`] with the object's state every step
//! before [`Human::force`]; `goals` progress only through it.

use serde::{Deserialize, Serialize};

/// One waypoint of the intended path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Time, s.
    pub t: f64,
    /// Pose `[x, y, z, yaw]`.
    pub pose: [f64; 4],
}

/// What the human means to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Intent {
    /// Not touching the object: no force at all.
    Absent,
    /// Hold still (push nothing beyond compliance around the start).
    Idle,
    /// Push with a constant force `[F_x, F_y, F_z, τ_z]` from `start` for `duration` s.
    ConstantForce {
        /// The force.
        force: [f64; 4],
        /// Start time, s.
        start: f64,
        /// Duration, s.
        duration: f64,
    },
    /// Move along waypoints (minimum-jerk between consecutive ones).
    Path {
        /// The waypoints, times strictly increasing.
        waypoints: Vec<Waypoint>,
    },
    /// Visit goals in turn: from `start`, move to each goal in `move_time`
    /// s (minimum-jerk); when the object is within `tolerance` m of it, pause
    /// `dwell` s, then move on to the next. Holds at the last goal.
    Goals {
        /// Poses `[x, y, z, yaw]` in the order visited.
        goals: Vec<[f64; 4]>,
        /// When the first move starts, s.
        #[serde(default)]
        start: f64,
        /// Duration of one move, s.
        move_time: f64,
        /// Pause at a reached goal before moving on, s.
        #[serde(default)]
        dwell: f64,
        /// Translational distance at which a goal counts as reached, m.
        tolerance: f64,
        /// … with the object slower than this, m/s (the partner waits for
        /// it to settle at the goal).
        #[serde(default = "reach_speed")]
        reach_speed: f64,
    },
}

fn reach_speed() -> f64 {
    0.02
}

/// A lateral shake of the hands.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shake {
    /// Amplitude, m.
    pub amplitude: f64,
    /// Frequency, Hz.
    pub frequency: f64,
    /// Start time, s.
    pub start: f64,
    /// Duration, s.
    pub duration: f64,
    /// Direction in the xy plane, rad (0: along x).
    #[serde(default)]
    pub direction: f64,
}

/// A torque the partner applies to the object about a world axis, on top
/// of the intent (turning or tilting what is held), ramped in and out
/// over `ramp` s (a raised-cosine edge, so the torque is continuous).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Twist {
    /// The torque `[τ_x, τ_y, τ_z]` in the world frame at full strength, N·m.
    pub torque: [f64; 3],
    /// Start time, s.
    pub start: f64,
    /// Duration at full strength plus the two ramps, s (≥ 2 · ramp).
    pub duration: f64,
    /// Length of each ramp, s.
    #[serde(default)]
    pub ramp: f64,
}

impl Twist {
    /// The torque at time t.
    pub fn at(&self, t: f64) -> [f64; 3] {
        let (t0, t1) = (self.start, self.start + self.duration);
        if t < t0 || t > t1 {
            return [0.0; 3];
        }
        let edge = |u: f64| 0.5 - 0.5 * (std::f64::consts::PI * u).cos();
        let g = if self.ramp <= 0.0 {
            1.0
        } else if t < t0 + self.ramp {
            edge((t - t0) / self.ramp)
        } else if t > t1 - self.ramp {
            edge((t1 - t) / self.ramp)
        } else {
            1.0
        };
        self.torque.map(|v| g * v)
    }
}

/// Parameters of the human partner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HumanParams {
    /// What they mean to do.
    pub intent: Intent,
    /// Arm stiffness K_h per axis.
    pub stiffness: [f64; 4],
    /// Arm damping D_h per axis.
    pub damping: [f64; 4],
    /// Largest force they apply, N.
    pub max_force: f64,
    /// Tremor amplitude, N.
    pub tremor_amplitude: f64,
    /// Tremor frequency, Hz.
    pub tremor_frequency: f64,
    /// Optional shake.
    pub shake: Option<Shake>,
    /// Reaction to a robot that leads along the intended move: 0 insists on
    /// the own timing, 1 lets it lead completely (see the module doc).
    pub yield_to_lead: f64,
    /// Torques about world axes on top of the intent (`[[human.twist]]`),
    /// summed where they overlap.
    pub twist: Vec<Twist>,
}

impl Default for HumanParams {
    fn default() -> Self {
        HumanParams {
            intent: Intent::Idle,
            stiffness: [300.0, 300.0, 300.0, 5.0],
            damping: [60.0, 60.0, 60.0, 1.0],
            max_force: 60.0,
            tremor_amplitude: 0.0,
            tremor_frequency: 10.0,
            shake: None,
            yield_to_lead: 0.0,
            twist: Vec::new(),
        }
    }
}

impl HumanParams {
    /// Check the parameters; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let fin = |name: &str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(format!("human.{name}: must be finite"))
            }
        };
        fin("stiffness", &self.stiffness)?;
        fin("damping", &self.damping)?;
        if self
            .stiffness
            .iter()
            .chain(self.damping.iter())
            .any(|v| *v < 0.0)
        {
            return Err("human.stiffness/damping: must be >= 0".into());
        }
        if !(self.max_force.is_finite() && self.max_force > 0.0) {
            return Err("human.max_force: must be finite and > 0".into());
        }
        fin("tremor", &[self.tremor_amplitude, self.tremor_frequency])?;
        for (i, w) in self.twist.iter().enumerate() {
            if !w.torque.iter().all(|v| v.is_finite()) {
                return Err(format!("human.twist[{i}].torque: must be finite"));
            }
            if !(w.start.is_finite() && w.start >= 0.0) {
                return Err(format!("human.twist[{i}].start: must be finite and >= 0"));
            }
            if !(w.ramp.is_finite() && w.ramp >= 0.0) {
                return Err(format!("human.twist[{i}].ramp: must be finite and >= 0"));
            }
            if !(w.duration.is_finite() && w.duration >= 2.0 * w.ramp) {
                return Err(format!(
                    "human.twist[{i}].duration: must be finite and >= 2 × ramp"
                ));
            }
        }
        match &self.intent {
            Intent::Idle | Intent::Absent | Intent::Goals { .. } => {}
            Intent::ConstantForce {
                force,
                start,
                duration,
            } => {
                fin("intent.force", force)?;
                if !(start.is_finite() && duration.is_finite() && *duration >= 0.0) {
                    return Err("human.intent: start/duration must be finite, duration >= 0".into());
                }
            }
            Intent::Path { waypoints } => {
                if waypoints.is_empty() {
                    return Err("human.intent.waypoints: needs at least one waypoint".into());
                }
                for w in waypoints {
                    fin("intent.waypoints", &w.pose)?;
                    fin("intent.waypoints.t", &[w.t])?;
                }
                if waypoints.windows(2).any(|w| w[1].t <= w[0].t) {
                    return Err("human.intent.waypoints: times must be strictly increasing".into());
                }
            }
        }
        if let Intent::Goals {
            goals,
            start,
            move_time,
            dwell,
            tolerance,
            reach_speed,
        } = &self.intent
        {
            if !(reach_speed.is_finite() && *reach_speed > 0.0) {
                return Err("human.intent.reach_speed: must be finite and > 0".into());
            }
            if goals.is_empty() {
                return Err("human.intent.goals: needs at least one goal".into());
            }
            for g in goals {
                fin("intent.goals", g)?;
            }
            if !(start.is_finite() && *start >= 0.0) {
                return Err("human.intent.start: must be finite and >= 0".into());
            }
            if !(move_time.is_finite() && *move_time > 0.0) {
                return Err("human.intent.move_time: must be finite and > 0".into());
            }
            if !(dwell.is_finite() && *dwell >= 0.0) {
                return Err("human.intent.dwell: must be finite and >= 0".into());
            }
            if !(tolerance.is_finite() && *tolerance > 0.0) {
                return Err("human.intent.tolerance: must be finite and > 0".into());
            }
        }
        if !(self.yield_to_lead.is_finite() && (0.0..=1.0).contains(&self.yield_to_lead)) {
            return Err("human.yield_to_lead: must be in [0, 1]".into());
        }
        if let Some(s) = &self.shake {
            fin(
                "shake",
                &[s.amplitude, s.frequency, s.start, s.duration, s.direction],
            )?;
        }
        Ok(())
    }
}

/// One move of the reference: from `a` to `b` over `duration` s from `t0`
/// (a hold when `a == b`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Move {
    a: [f64; 4],
    b: [f64; 4],
    t0: f64,
    duration: f64,
}

impl Move {
    fn hold(p: [f64; 4]) -> Self {
        Move {
            a: p,
            b: p,
            t0: 0.0,
            duration: 1.0,
        }
    }

    /// The nominal progress s(τ) and its time derivative at t.
    fn progress(&self, t: f64) -> (f64, f64) {
        let (s, ds) = min_jerk((t - self.t0) / self.duration);
        if t < self.t0 || t > self.t0 + self.duration {
            (s, 0.0)
        } else {
            (s, ds / self.duration)
        }
    }
}

/// The human partner.
#[derive(Debug, Clone)]
pub struct Human {
    p: HumanParams,
    origin: [f64; 4],
    /// `goals`: index of the goal being moved to (= number of goals when done).
    goal: usize,
    /// `goals`: where the current move starts and when.
    from: [f64; 4],
    since: f64,
    /// `goals`: when each goal was reached, s.
    reached: Vec<f64>,
    /// The reference of the latest [`Human::observe`].
    last: Option<([f64; 4], [f64; 4])>,
}

fn min_jerk(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let s = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
    let ds = 30.0 * t * t * (1.0 - t) * (1.0 - t);
    (s, ds)
}

fn dist3(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl Human {
    /// A partner starting at `origin` (the object's start pose).
    pub fn new(p: HumanParams, origin: [f64; 4]) -> Self {
        let since = match &p.intent {
            Intent::Goals { start, .. } => *start,
            _ => 0.0,
        };
        Human {
            p,
            origin,
            goal: 0,
            from: origin,
            since,
            reached: Vec::new(),
            last: None,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &HumanParams {
        &self.p
    }

    /// `goals`: the times (s) at which the partner found each goal reached.
    pub fn goals_reached(&self) -> &[f64] {
        &self.reached
    }

    /// True when the reference depends on the robot (a `goals` intent, or
    /// `yield_to_lead > 0`).
    pub fn reacts(&self) -> bool {
        matches!(self.p.intent, Intent::Goals { .. }) || self.p.yield_to_lead > 0.0
    }

    /// The current move of the intended path at time t.
    fn current_move(&self, t: f64) -> Move {
        match &self.p.intent {
            Intent::Idle | Intent::Absent | Intent::ConstantForce { .. } => Move::hold(self.origin),
            Intent::Path { waypoints } => {
                let Some(first) = waypoints.first() else {
                    return Move::hold(self.origin);
                };
                if t <= first.t {
                    return Move::hold(first.pose);
                }
                for w in waypoints.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    if t <= b.t {
                        return Move {
                            a: a.pose,
                            b: b.pose,
                            t0: a.t,
                            duration: b.t - a.t,
                        };
                    }
                }
                Move::hold(waypoints[waypoints.len() - 1].pose)
            }
            Intent::Goals {
                goals, move_time, ..
            } => match goals.get(self.goal) {
                Some(b) => Move {
                    a: self.from,
                    b: *b,
                    t0: self.since,
                    duration: *move_time,
                },
                None => Move::hold(self.from),
            },
        }
    }

    /// The intended pose and velocity at time t, before any reaction to
    /// the robot (the partner's own plan).
    pub fn nominal(&self, t: f64) -> ([f64; 4], [f64; 4]) {
        let m = self.current_move(t);
        let (s, ds) = m.progress(t);
        let mut p = [0.0; 4];
        let mut v = [0.0; 4];
        for i in 0..4 {
            p[i] = m.a[i] + (m.b[i] - m.a[i]) * s;
            v[i] = (m.b[i] - m.a[i]) * ds;
        }
        (p, v)
    }

    /// The reference `r, ṙ` at time t for the object at `x, ẋ`: the
    /// nominal plan with the reaction to a leading robot (module doc, 3).
    pub fn reference(&self, t: f64, x: &[f64; 4], v: &[f64; 4]) -> ([f64; 4], [f64; 4]) {
        let (pn, vn) = self.nominal(t);
        let y = self.p.yield_to_lead;
        let m = self.current_move(t);
        let d = [m.b[0] - m.a[0], m.b[1] - m.a[1], m.b[2] - m.a[2]];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if y <= 0.0 || len < 1e-9 {
            return (pn, vn);
        }
        let u = [d[0] / len, d[1] / len, d[2] / len];
        let along = |p: &[f64; 4]| (0..3).map(|i| (p[i] - m.a[i]) * u[i]).sum::<f64>();
        let (ph, pw) = (along(&pn), (0..3).map(|i| vn[i] * u[i]).sum::<f64>());
        let p_obj = along(x);
        if p_obj <= ph {
            return (pn, vn);
        }
        let w_obj = (0..3).map(|i| v[i] * u[i]).sum::<f64>();
        let pr = ph + y * (p_obj.min(len) - ph);
        // min(p, L) moves with the object until it clamps at the end.
        let w_clamped = if p_obj < len { w_obj } else { 0.0 };
        let wr = pw + y * (w_clamped - pw);
        let frac = pr / len;
        let mut r = [0.0; 4];
        let mut rv = [0.0; 4];
        for i in 0..4 {
            r[i] = m.a[i] + (m.b[i] - m.a[i]) * frac;
            rv[i] = (m.b[i] - m.a[i]) * wr / len;
        }
        (r, rv)
    }

    /// The partner's torque on the object about the world axes at time t
    /// (`twist`, zero without one; absent: none).
    pub fn torque(&self, t: f64) -> [f64; 3] {
        if matches!(self.p.intent, Intent::Absent) {
            return [0.0; 3];
        }
        self.p.twist.iter().fold([0.0; 3], |acc, w| {
            let v = w.at(t);
            [acc[0] + v[0], acc[1] + v[1], acc[2] + v[2]]
        })
    }

    /// The partner feels the object at `x, ẋ` at time t: a `goals` partner
    /// checks whether the goal is reached (then pauses and moves on), and
    /// the reference is updated. Call once per step before [`Human::force`].
    pub fn observe(&mut self, t: f64, x: &[f64; 4], v: &[f64; 4]) {
        if let Intent::Goals {
            goals,
            dwell,
            tolerance,
            reach_speed,
            ..
        } = &self.p.intent
        {
            let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            while let Some(g) = goals.get(self.goal) {
                if dist3(x, g) > *tolerance || speed > *reach_speed {
                    break;
                }
                self.reached.push(t);
                self.from = *g;
                self.since = t + dwell;
                self.goal += 1;
            }
        }
        self.last = Some(self.reference(t, x, v));
    }

    /// The intended pose and velocity at time t: the reference of the latest
    /// [`Human::observe`] for a partner that reacts to the robot, else the
    /// partner's own plan at t.
    pub fn intended(&self, t: f64) -> ([f64; 4], [f64; 4]) {
        match self.last {
            Some(r) if self.reacts() => r,
            _ => self.nominal(t),
        }
    }
    /// The shake displacement and velocity at time t.
    pub fn shake(&self, t: f64) -> ([f64; 4], [f64; 4]) {
        let Some(s) = &self.p.shake else {
            return ([0.0; 4], [0.0; 4]);
        };
        if t < s.start || t > s.start + s.duration {
            return ([0.0; 4], [0.0; 4]);
        }
        let w = 2.0 * std::f64::consts::PI * s.frequency;
        let ph = w * (t - s.start);
        let (d, v) = (s.amplitude * ph.sin(), s.amplitude * w * ph.cos());
        let (c, sn) = (s.direction.cos(), s.direction.sin());
        ([d * c, d * sn, 0.0, 0.0], [v * c, v * sn, 0.0, 0.0])
    }

    /// The force the human applies at time t given the object's state.
    pub fn force(&self, t: f64, x: &[f64; 4], v: &[f64; 4]) -> [f64; 4] {
        let mut f = [0.0; 4];
        if matches!(self.p.intent, Intent::Absent) {
            return f;
        }
        if let Intent::ConstantForce {
            force,
            start,
            duration,
        } = &self.p.intent
        {
            if t >= *start && t < start + duration {
                f = *force;
            }
        } else {
            let (xh, vh) = self.reference(t, x, v);
            let (sx, sv) = self.shake(t);
            for i in 0..4 {
                f[i] = self.p.stiffness[i] * (xh[i] + sx[i] - x[i])
                    + self.p.damping[i] * (vh[i] + sv[i] - v[i]);
            }
        }
        if self.p.tremor_amplitude != 0.0 {
            let n = self.p.tremor_amplitude
                * (2.0 * std::f64::consts::PI * self.p.tremor_frequency * t).sin();
            f[0] += n;
            f[1] += 0.7 * n;
        }
        let norm = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        if norm > self.p.max_force && !matches!(self.p.intent, Intent::ConstantForce { .. }) {
            let s = self.p.max_force / norm;
            for fi in f.iter_mut().take(3) {
                *fi *= s;
            }
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn partner(intent: Intent, y: f64) -> Human {
        Human::new(
            HumanParams {
                intent,
                stiffness: [200.0, 200.0, 200.0, 5.0],
                damping: [40.0, 40.0, 40.0, 1.0],
                max_force: 1e6,
                yield_to_lead: y,
                ..HumanParams::default()
            },
            [0.0; 4],
        )
    }

    fn line() -> Intent {
        Intent::Path {
            waypoints: vec![
                Waypoint {
                    t: 0.0,
                    pose: [0.0; 4],
                },
                Waypoint {
                    t: 2.0,
                    pose: [0.4, 0.0, 0.0, 0.0],
                },
            ],
        }
    }

    #[test]
    fn without_yield_the_force_is_the_spring_damper_around_the_timed_path() {
        let h = partner(line(), 0.0);
        let t = 0.7;
        let (xh, vh) = h.nominal(t);
        // closed form of the minimum-jerk segment
        let tau: f64 = t / 2.0;
        let s = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
        assert!((xh[0] - 0.4 * s).abs() < 1e-12);
        let (x, v) = ([xh[0] + 0.05, 0.01, 0.0, 0.0], [0.3, 0.0, 0.0, 0.0]);
        let f = h.force(t, &x, &v);
        assert!((f[0] - (200.0 * -0.05 + 40.0 * (vh[0] - 0.3))).abs() < 1e-9);
        assert!((f[1] - (200.0 * -0.01)).abs() < 1e-9);
    }

    #[test]
    fn a_leading_robot_is_followed_along_the_track_and_corrected_across() {
        let t = 0.7;
        let (xh, vh) = partner(line(), 1.0).nominal(t);
        // Ahead along the track by 5 cm, 1 cm off to the side, faster.
        let (x, v) = (
            [xh[0] + 0.05, 0.01, 0.0, 0.0],
            [vh[0] + 0.1, 0.02, 0.0, 0.0],
        );
        let f = partner(line(), 1.0).force(t, &x, &v);
        assert!(f[0].abs() < 1e-9, "no push or brake along the track: {f:?}");
        assert!((f[1] - (-200.0 * 0.01 - 40.0 * 0.02)).abs() < 1e-9, "{f:?}");
        // Half yield: half the along-track force of the stiff partner.
        let stiff = partner(line(), 0.0).force(t, &x, &v);
        let half = partner(line(), 0.5).force(t, &x, &v);
        assert!(
            (half[0] - 0.5 * stiff[0]).abs() < 1e-9,
            "{half:?} {stiff:?}"
        );
        // Behind: the partner pulls exactly as the stiff one does.
        let (xb, vb) = ([xh[0] - 0.05, 0.0, 0.0, 0.0], [0.0; 4]);
        assert_eq!(
            partner(line(), 1.0).force(t, &xb, &vb),
            partner(line(), 0.0).force(t, &xb, &vb)
        );
        // Beyond the end of the move the partner holds the end.
        let (xe, ve) = ([0.45, 0.0, 0.0, 0.0], [0.0; 4]);
        let fe = partner(line(), 1.0).force(1.0, &xe, &ve);
        let (r, _) = partner(line(), 1.0).reference(1.0, &xe, &ve);
        assert!((r[0] - 0.4).abs() < 1e-12 && fe[0] < 0.0, "{r:?} {fe:?}");
    }

    #[test]
    fn goals_wait_for_the_object_pause_and_move_on() {
        let goals = Intent::Goals {
            goals: vec![[0.2, 0.0, 0.0, 0.0], [0.2, 0.2, 0.0, 0.0]],
            start: 0.5,
            move_time: 1.0,
            dwell: 0.3,
            tolerance: 0.01,
            reach_speed: 0.02,
        };
        let mut h = partner(goals, 0.0);
        let still = [0.0; 4];
        // Before the start: hold the origin.
        h.observe(0.2, &[0.0; 4], &still);
        assert_eq!(h.intended(0.2).0, [0.0; 4]);
        // The object lags: long after the nominal move ended the partner
        // still wants goal 0 and has not moved on.
        h.observe(3.0, &[0.1, 0.0, 0.0, 0.0], &still);
        assert_eq!(h.goals_reached(), &[] as &[f64]);
        assert!((h.intended(3.0).0[0] - 0.2).abs() < 1e-12);
        // Within tolerance but too fast: not reached.
        h.observe(3.1, &[0.195, 0.0, 0.0, 0.0], &[0.05, 0.0, 0.0, 0.0]);
        assert!(h.goals_reached().is_empty());
        // Settled at the goal: reached; the pause holds goal 0 …
        h.observe(3.2, &[0.195, 0.0, 0.0, 0.0], &still);
        assert_eq!(h.goals_reached(), &[3.2]);
        h.observe(3.4, &[0.2, 0.0, 0.0, 0.0], &still);
        assert_eq!(h.intended(3.4).0, [0.2, 0.0, 0.0, 0.0]);
        // … then the move to goal 1 starts at 3.5 s and ends at 4.5 s.
        h.observe(4.0, &[0.2, 0.0, 0.0, 0.0], &still);
        let r = h.intended(4.0).0;
        assert!((r[1] - 0.1).abs() < 1e-12, "half way at mid-move: {r:?}");
        h.observe(5.0, &[0.2, 0.2, 0.0, 0.0], &still);
        assert_eq!(h.goals_reached(), &[3.2, 5.0]);
        h.observe(9.0, &[0.2, 0.2, 0.0, 0.0], &still);
        assert_eq!(h.intended(9.0).0, [0.2, 0.2, 0.0, 0.0]);
    }

    #[test]
    fn a_pausing_goals_partner_follows_a_robot_that_moves_on_his_way() {
        let goals = Intent::Goals {
            goals: vec![[0.2, 0.0, 0.0, 0.0], [0.2, 0.2, 0.0, 0.0]],
            start: 0.0,
            move_time: 1.0,
            dwell: 1.0,
            tolerance: 0.01,
            reach_speed: 0.02,
        };
        let mut h = partner(goals, 1.0);
        h.observe(1.5, &[0.2, 0.0, 0.0, 0.0], &[0.0; 4]);
        assert_eq!(h.goals_reached().len(), 1);
        // During the pause the robot heads for goal 1: followed, not held.
        let (x, v) = ([0.2, 0.05, 0.0, 0.0], [0.0, 0.1, 0.0, 0.0]);
        let f = h.force(1.8, &x, &v);
        assert!(f[1].abs() < 1e-9, "{f:?}");
        // Toward somewhere else: held back.
        let (x, v) = ([0.2, -0.05, 0.0, 0.0], [0.0, -0.1, 0.0, 0.0]);
        assert!(h.force(1.8, &x, &v)[1] > 10.0);
    }

    #[test]
    fn bad_reaction_and_goal_parameters_are_refused_by_key() {
        let mut p = HumanParams {
            yield_to_lead: 1.5,
            ..HumanParams::default()
        };
        assert!(p.validate().unwrap_err().contains("yield_to_lead"));
        p.yield_to_lead = 0.5;
        p.intent = Intent::Goals {
            goals: vec![],
            start: 0.0,
            move_time: 1.0,
            dwell: 0.0,
            tolerance: 0.01,
            reach_speed: 0.02,
        };
        assert!(p.validate().unwrap_err().contains("goals"));
        p.intent = Intent::Goals {
            goals: vec![[0.0; 4]],
            start: 0.0,
            move_time: 0.0,
            dwell: 0.0,
            tolerance: 0.01,
            reach_speed: 0.02,
        };
        assert!(p.validate().unwrap_err().contains("move_time"));
    }
}
