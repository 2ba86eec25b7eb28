//! The human partner model.
//!
//! The partner holds the other end of the carried object and means to move
//! it along an intended path `x_h(t)` (waypoints joined by minimum-jerk
//! segments), or simply pushes with a constant force. Their arm is compliant:
//! they push with
//!
//! ```text
//! f_h = K_h (x_h(t) + s(t) − x) + D_h (ẋ_h(t) + ṡ(t) − ẋ) + n(t),   ‖f_h‖ ≤ F_max
//! ```
//!
//! where `x, ẋ` is the object's actual state (so they react to a robot that
//! lags or leads), `s(t)` an optional shake (a lateral oscillation of the
//! hands, seed 000's false-positive experiment) and `n(t)` physiological
//! tremor (a sinusoid, 8–12 Hz typical). All parameters come from the
//! scenario file.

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
        match &self.intent {
            Intent::Idle | Intent::Absent => {}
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
        if let Some(s) = &self.shake {
            fin(
                "shake",
                &[s.amplitude, s.frequency, s.start, s.duration, s.direction],
            )?;
        }
        Ok(())
    }
}

/// The human partner.
#[derive(Debug, Clone)]
pub struct Human {
    p: HumanParams,
    origin: [f64; 4],
}

fn min_jerk(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let s = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
    let ds = 30.0 * t * t * (1.0 - t) * (1.0 - t);
    (s, ds)
}

impl Human {
    /// A partner starting at `origin` (the object's start pose).
    pub fn new(p: HumanParams, origin: [f64; 4]) -> Self {
        Human { p, origin }
    }

    /// The parameters.
    pub fn params(&self) -> &HumanParams {
        &self.p
    }

    /// The intended pose and velocity at time t.
    pub fn intended(&self, t: f64) -> ([f64; 4], [f64; 4]) {
        match &self.p.intent {
            Intent::Idle | Intent::Absent | Intent::ConstantForce { .. } => (self.origin, [0.0; 4]),
            Intent::Path { waypoints } => {
                let first = waypoints[0];
                if t <= first.t {
                    return (first.pose, [0.0; 4]);
                }
                for w in waypoints.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    if t <= b.t {
                        let d = b.t - a.t;
                        let (s, ds) = min_jerk((t - a.t) / d);
                        let mut p = [0.0; 4];
                        let mut v = [0.0; 4];
                        for i in 0..4 {
                            p[i] = a.pose[i] + (b.pose[i] - a.pose[i]) * s;
                            v[i] = (b.pose[i] - a.pose[i]) * ds / d;
                        }
                        return (p, v);
                    }
                }
                (waypoints[waypoints.len() - 1].pose, [0.0; 4])
            }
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
            let (xh, vh) = self.intended(t);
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
