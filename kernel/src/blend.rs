//! Shared-force blending (seed 003 eq. 7, design §5).
//!
//! Symbols: `x_c, ẋ_c` the commanded state (the admittance state), `x_d, ẋ_d`
//! the plan's desired state ([`Setpoint`]), `K_p, K_d` per-axis gains, `f_h`
//! the processed human force, `g_a ∈ [0, 1]` the autonomy gain:
//!
//! ```text
//! f_a   = K_p (x_d − x_c) + K_d (ẋ_d − ẋ_c)
//! f_tot = f_h + g_a · f_a
//! ```
//!
//! The yaw error is wrapped to (−π, π]. g_a changes only through a
//! [`JerkLimitedRamp`]. Its target follows the [`Mode`]:
//!
//! - **Passive**: 0 — the robot only follows the human.
//! - **Guided**: after a target is reached, 0 until the human guides (the
//!   human force exceeds the guidance threshold), then 1 toward the selected
//!   target. The step that takes up the guidance reports
//!   [`BlendOutput::engaged`]: the executive then starts the trajectory to
//!   the target from the robot's current state, so x_d does not run ahead
//!   while the robot waits.
//! - **Proactive**: 1 whenever a target is active.

use crate::config::{non_negative, positive, ConfigError};
use crate::ramp::{JerkLimitedRamp, RampConfig};
use crate::setpoint::Setpoint;
use crate::{TaskVector, AXES};
use tandem_hal::msg::Mode;

/// Capacity (samples) of each averaging window of the g_a ramp.
pub const RAMP_WINDOW: usize = 128;

/// Configuration of the blending.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct BlendConfig {
    /// K_p per axis (N/m, N·m/rad).
    pub kp: TaskVector,
    /// K_d per axis (N·s/m, N·m·s/rad).
    pub kd: TaskVector,
    /// The g_a ramp.
    pub ramp: RampConfig,
    /// Human force magnitude (N, translational) that counts as guidance in
    /// guided mode.
    pub guidance_force: f64,
    /// Largest |f_a| per translational axis (N); the autonomous force never
    /// exceeds it.
    pub max_autonomous_force: f64,
}

impl Default for BlendConfig {
    fn default() -> Self {
        BlendConfig {
            kp: [60.0, 60.0, 60.0, 4.0],
            kd: [30.0, 30.0, 30.0, 2.0],
            ramp: RampConfig {
                rate: 2.0,
                accel_time: 0.1,
                jerk_time: 0.1,
            },
            guidance_force: 4.0,
            max_autonomous_force: 30.0,
        }
    }
}

const KP: [&str; 4] = ["blend.kp[x]", "blend.kp[y]", "blend.kp[z]", "blend.kp[yaw]"];
const KD: [&str; 4] = ["blend.kd[x]", "blend.kd[y]", "blend.kd[z]", "blend.kd[yaw]"];

impl BlendConfig {
    /// Check every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (((kpn, kp), kdn), kd) in KP
            .iter()
            .zip(self.kp.iter())
            .zip(KD.iter())
            .zip(self.kd.iter())
        {
            non_negative(kpn, *kp)?;
            non_negative(kdn, *kd)?;
        }
        positive("blend.guidance_force", self.guidance_force)?;
        positive("blend.max_autonomous_force", self.max_autonomous_force)?;
        Ok(())
    }
}

/// Inputs of one blending step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlendInput<'a> {
    /// Commanded position x_c.
    pub position: &'a TaskVector,
    /// Commanded velocity ẋ_c.
    pub velocity: &'a TaskVector,
    /// The plan's desired state; `None` when no target is active.
    pub setpoint: Option<&'a Setpoint>,
    /// Processed human force f_h.
    pub human_force: &'a TaskVector,
    /// How the partner's guidance stands to the target (design §12).
    pub selection: Selection,
}

/// How the partner's guidance stands to the active target, as the task
/// stage reads it (seed 003: the LSTM's class for the winner).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Selection {
    /// No target contention: the plan selects the target.
    Plan,
    /// The guidance is recognised as concordant with the winner (Concorde
    /// or Deviation Concorde assigned, h_i > 0 in eq. 5).
    Recognised,
    /// No class assigned for the winner yet (or a concordant one below λ).
    Unconfirmed,
    /// The guidance opposes the winner (Opposite or Deviation Opposite):
    /// no target counts as selected, so f_a is nullified (seed 003, low
    /// level control) until the contention has a winner it does not oppose.
    Opposed,
    /// The contention has no winner (no eligible behaviour): f_a is
    /// nullified as for [`Selection::Opposed`], the partner leads.
    Unselected,
}

/// Result of one blending step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BlendOutput {
    /// f_a.
    pub autonomous_force: TaskVector,
    /// f_tot.
    pub total_force: TaskVector,
    /// g_a.
    pub autonomy_gain: f64,
    /// True in the step where guided mode took up the human's guidance
    /// (waiting → assisting): the target is selected now, so the executive
    /// starts the trajectory to it from the current state (seed 003: "once a
    /// new desired waypoint is selected, … a trajectory connecting the
    /// current position of the manipulator and the waypoint").
    pub engaged: bool,
}

/// Where guided mode is in its cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuidedPhase {
    /// Waiting for the human to guide (g_a → 0).
    Waiting,
    /// Assisting toward the target (g_a → 1).
    Assisting,
}

/// The blending state. Construct with [`Blender::new`].
#[derive(Debug, Clone)]
pub struct Blender {
    cfg: BlendConfig,
    mode: Mode,
    phase: GuidedPhase,
    /// Proactive mode yielded to opposing guidance (g_a → 0).
    yielded: bool,
    ramp: JerkLimitedRamp<RAMP_WINDOW>,
}

/// Wrap an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use core::f64::consts::PI;
    if !a.is_finite() {
        return 0.0;
    }
    let mut r = libm::remainder(a, 2.0 * PI);
    if r <= -PI {
        r += 2.0 * PI;
    }
    r
}

impl Blender {
    /// A blender in passive mode with g_a = 0, stepped every `dt`.
    pub fn new(cfg: BlendConfig, dt: f64) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let ramp = JerkLimitedRamp::new(&cfg.ramp, dt, 0.0)?;
        Ok(Blender {
            cfg,
            mode: Mode::Passive,
            phase: GuidedPhase::Waiting,
            yielded: false,
            ramp,
        })
    }

    /// The active mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Change the mode (g_a ramps, never jumps).
    pub fn set_mode(&mut self, mode: Mode) {
        if mode != self.mode {
            self.mode = mode;
            self.phase = GuidedPhase::Waiting;
            self.yielded = false;
        }
    }

    /// Guided mode's phase.
    pub fn guided_phase(&self) -> GuidedPhase {
        self.phase
    }

    /// Tell the blender the active target was reached: guided mode returns
    /// g_a to 0 and waits for guidance.
    pub fn target_reached(&mut self) {
        self.phase = GuidedPhase::Waiting;
    }

    /// Ramp g_a to 0 and hold it there (for hold, fault, disable) by
    /// switching guided mode back to waiting; passive/proactive follow their rule.
    pub fn reset_gain(&mut self) {
        self.ramp.reset(0.0);
        self.phase = GuidedPhase::Waiting;
    }

    /// The current g_a.
    pub fn autonomy_gain(&self) -> f64 {
        self.ramp.value()
    }

    /// One 1 kHz step.
    ///
    /// g_a's target: 0 in passive mode, without a setpoint, while the
    /// guidance opposes the winner or with no winner
    /// ([`Selection::Opposed`], [`Selection::Unselected`]); 1 in proactive
    /// mode otherwise; in guided mode 1 once the guidance was taken up —
    /// a push of at least `guidance_force` with the target selected by the
    /// plan or recognised — until the target is reached or the guidance
    /// opposes it (or the contention has no winner). `engaged` marks the
    /// step where the robot starts (again) toward its target: guided
    /// take-up, or proactive after it yielded.
    pub fn step(&mut self, input: &BlendInput<'_>) -> BlendOutput {
        let fh = input.human_force;
        let push =
            libm::sqrt(fh[0] * fh[0] + fh[1] * fh[1] + fh[2] * fh[2]) >= self.cfg.guidance_force;
        let selected = matches!(input.selection, Selection::Plan | Selection::Recognised);
        let opposed = matches!(input.selection, Selection::Opposed | Selection::Unselected);
        let mut engaged = false;
        let target = match (self.mode, input.setpoint) {
            (_, None) | (Mode::Passive, _) => 0.0,
            (Mode::Proactive, Some(_)) => {
                if opposed {
                    self.yielded = true;
                    0.0
                } else {
                    if self.yielded {
                        self.yielded = false;
                        engaged = true;
                    }
                    1.0
                }
            }
            (Mode::Guided, Some(_)) => {
                if opposed {
                    self.phase = GuidedPhase::Waiting;
                }
                if self.phase == GuidedPhase::Waiting && push && selected {
                    self.phase = GuidedPhase::Assisting;
                    engaged = true;
                }
                if self.phase == GuidedPhase::Assisting {
                    1.0
                } else {
                    0.0
                }
            }
        };
        self.ramp.set_target(target);
        let g = crate::num::clamp(self.ramp.step(), 0.0, 1.0);
        let mut out = self.forces(input, g);
        out.engaged = engaged;
        out
    }

    /// f_a and f_tot for `input` at the gain of `previous`, without stepping
    /// the ramp: for the tick in which the executive replaced the setpoint
    /// after [`BlendOutput::engaged`].
    pub fn recompute(&self, input: &BlendInput<'_>, previous: &BlendOutput) -> BlendOutput {
        let mut out = self.forces(input, previous.autonomy_gain);
        out.engaged = previous.engaged;
        out
    }

    fn forces(&self, input: &BlendInput<'_>, g: f64) -> BlendOutput {
        let fh = input.human_force;
        let mut fa = [0.0; AXES];
        if let Some(sp) = input.setpoint {
            for i in 0..AXES {
                let (Some(xd), Some(vd), Some(xc), Some(vc), Some(kp), Some(kd), Some(out)) = (
                    sp.position.get(i),
                    sp.velocity.get(i),
                    input.position.get(i),
                    input.velocity.get(i),
                    self.cfg.kp.get(i),
                    self.cfg.kd.get(i),
                    fa.get_mut(i),
                ) else {
                    continue;
                };
                let ex = if i == 3 { wrap_angle(xd - xc) } else { xd - xc };
                let f = kp * ex + kd * (vd - vc);
                let lim = if i == 3 {
                    self.cfg.max_autonomous_force * 0.1
                } else {
                    self.cfg.max_autonomous_force
                };
                *out = if f.is_finite() {
                    crate::num::clamp(f, -lim, lim)
                } else {
                    0.0
                };
            }
        }
        let mut ft = [0.0; AXES];
        for ((t, h), a) in ft.iter_mut().zip(fh.iter()).zip(fa.iter()) {
            let h = if h.is_finite() { *h } else { 0.0 };
            *t = h + g * a;
        }
        BlendOutput {
            autonomous_force: fa,
            total_force: ft,
            autonomy_gain: g,
            engaged: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input<'a>(
        x: &'a TaskVector,
        v: &'a TaskVector,
        sp: Option<&'a Setpoint>,
        f: &'a TaskVector,
    ) -> BlendInput<'a> {
        BlendInput {
            position: x,
            velocity: v,
            setpoint: sp,
            human_force: f,
            selection: Selection::Plan,
        }
    }

    #[test]
    fn passive_is_pure_human_force() {
        let mut b = Blender::new(BlendConfig::default(), 1e-3).unwrap();
        let sp = Setpoint::at_rest([1.0, 0.0, 0.0, 0.0]);
        let (x, v, f) = ([0.0; 4], [0.0; 4], [3.0, -1.0, 0.0, 0.0]);
        for _ in 0..2000 {
            let o = b.step(&input(&x, &v, Some(&sp), &f));
            assert_eq!(o.total_force, f);
            assert_eq!(o.autonomy_gain, 0.0);
        }
    }

    #[test]
    fn proactive_ramps_to_full_autonomy_and_matches_eq7() {
        let cfg = BlendConfig::default();
        let mut b = Blender::new(cfg, 1e-3).unwrap();
        b.set_mode(Mode::Proactive);
        let sp = Setpoint {
            position: [0.2, 0.0, 0.0, 0.0],
            velocity: [0.1, 0.0, 0.0, 0.0],
            acceleration: [0.0; 4],
        };
        let (x, v, f) = ([0.0; 4], [0.05, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]);
        let mut prev = 0.0;
        let mut o = BlendOutput::default();
        for _ in 0..2000 {
            o = b.step(&input(&x, &v, Some(&sp), &f));
            assert!(o.autonomy_gain >= prev - 1e-15);
            prev = o.autonomy_gain;
        }
        assert_eq!(o.autonomy_gain, 1.0);
        let fa = 60.0 * 0.2 + 30.0 * (0.1 - 0.05);
        assert!((o.autonomous_force[0] - fa).abs() < 1e-12);
        assert!((o.total_force[0] - (1.0 + fa)).abs() < 1e-12);
    }

    fn with(sel: Selection, i: BlendInput<'_>) -> BlendInput<'_> {
        BlendInput {
            selection: sel,
            ..i
        }
    }

    #[test]
    fn guided_takes_up_only_guidance_recognised_for_the_winner() {
        let mut b = Blender::new(BlendConfig::default(), 1e-3).unwrap();
        b.set_mode(Mode::Guided);
        let sp = Setpoint::at_rest([0.2, 0.0, 0.0, 0.0]);
        let (x, v, push) = ([0.0; 4], [0.0; 4], [8.0, 0.0, 0.0, 0.0]);
        // A push the task stage has not recognised (or that opposes the
        // winner, or with no winner) is not taken up.
        for sel in [
            Selection::Unconfirmed,
            Selection::Opposed,
            Selection::Unselected,
        ] {
            for _ in 0..500 {
                let o = b.step(&with(sel, input(&x, &v, Some(&sp), &push)));
                assert!(!o.engaged);
                assert_eq!(o.autonomy_gain, 0.0);
            }
        }
        let o = b.step(&with(
            Selection::Recognised,
            input(&x, &v, Some(&sp), &push),
        ));
        assert!(o.engaged);
        for _ in 0..1000 {
            b.step(&with(
                Selection::Unconfirmed,
                input(&x, &v, Some(&sp), &[0.0; 4]),
            ));
        }
        assert_eq!(
            b.autonomy_gain(),
            1.0,
            "assisting goes on while unconfirmed"
        );
        // Opposition sends it back to waiting.
        for _ in 0..1000 {
            b.step(&with(
                Selection::Opposed,
                input(&x, &v, Some(&sp), &[0.0; 4]),
            ));
        }
        assert_eq!(b.autonomy_gain(), 0.0);
        assert_eq!(b.guided_phase(), GuidedPhase::Waiting);
    }

    #[test]
    fn proactive_yields_to_opposition_and_leads_again_after_it() {
        let mut b = Blender::new(BlendConfig::default(), 1e-3).unwrap();
        b.set_mode(Mode::Proactive);
        let sp = Setpoint::at_rest([0.2, 0.0, 0.0, 0.0]);
        let (x, v, f) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        for _ in 0..1000 {
            assert!(
                !b.step(&with(Selection::Unconfirmed, input(&x, &v, Some(&sp), &f)))
                    .engaged
            );
        }
        assert_eq!(
            b.autonomy_gain(),
            1.0,
            "proactive leads without confirmation"
        );
        let mut prev = 1.0;
        for _ in 0..1000 {
            let o = b.step(&with(Selection::Opposed, input(&x, &v, Some(&sp), &f)));
            assert!(!o.engaged && o.autonomy_gain <= prev + 1e-15);
            prev = o.autonomy_gain;
        }
        assert_eq!(b.autonomy_gain(), 0.0, "f_a nullified while opposed");
        let o = b.step(&with(Selection::Unconfirmed, input(&x, &v, Some(&sp), &f)));
        assert!(o.engaged, "leading again restarts the trajectory from here");
        for _ in 0..1000 {
            assert!(
                !b.step(&with(Selection::Unconfirmed, input(&x, &v, Some(&sp), &f)))
                    .engaged
            );
        }
        assert_eq!(b.autonomy_gain(), 1.0);
    }

    #[test]
    fn guided_waits_for_guidance_and_drops_after_reach() {
        let mut b = Blender::new(BlendConfig::default(), 1e-3).unwrap();
        b.set_mode(Mode::Guided);
        let sp = Setpoint::at_rest([0.2, 0.0, 0.0, 0.0]);
        let (x, v) = ([0.0; 4], [0.0; 4]);
        for _ in 0..1000 {
            assert_eq!(
                b.step(&input(&x, &v, Some(&sp), &[1.0, 0.0, 0.0, 0.0]))
                    .autonomy_gain,
                0.0
            );
        }
        b.step(&input(&x, &v, Some(&sp), &[5.0, 0.0, 0.0, 0.0]));
        for _ in 0..1000 {
            b.step(&input(&x, &v, Some(&sp), &[0.0; 4]));
        }
        assert_eq!(b.autonomy_gain(), 1.0);
        b.target_reached();
        for _ in 0..1000 {
            b.step(&input(&x, &v, Some(&sp), &[0.0; 4]));
        }
        assert_eq!(b.autonomy_gain(), 0.0);
    }

    #[test]
    fn guided_reports_the_step_that_takes_up_guidance_once() {
        let mut b = Blender::new(BlendConfig::default(), 1e-3).unwrap();
        b.set_mode(Mode::Guided);
        let sp = Setpoint::at_rest([0.2, 0.0, 0.0, 0.0]);
        let (x, v) = ([0.0; 4], [0.0; 4]);
        let push = [5.0, 0.0, 0.0, 0.0];
        assert!(
            !b.step(&input(&x, &v, Some(&sp), &[1.0, 0.0, 0.0, 0.0]))
                .engaged
        );
        let o = b.step(&input(&x, &v, Some(&sp), &push));
        assert!(o.engaged);
        assert!(!b.step(&input(&x, &v, Some(&sp), &push)).engaged);
        // recompute: same gain, forces against the new setpoint, no ramp step
        let here = Setpoint::at_rest([0.0; 4]);
        let g = b.autonomy_gain();
        let r = b.recompute(&input(&x, &v, Some(&here), &push), &o);
        assert_eq!(r.autonomous_force, [0.0; 4]);
        assert_eq!(r.autonomy_gain, o.autonomy_gain);
        assert_eq!(r.total_force, push);
        assert!(r.engaged);
        assert_eq!(b.autonomy_gain(), g);
        b.target_reached();
        assert!(b.step(&input(&x, &v, Some(&sp), &push)).engaged);
        // Proactive and passive never report it.
        b.set_mode(Mode::Proactive);
        assert!(!b.step(&input(&x, &v, Some(&sp), &push)).engaged);
    }

    #[test]
    fn gain_is_jerk_limited() {
        let cfg = BlendConfig::default();
        let mut b = Blender::new(cfg, 1e-3).unwrap();
        b.set_mode(Mode::Proactive);
        let sp = Setpoint::at_rest([0.2, 0.0, 0.0, 0.0]);
        let (x, v, f) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        let mut g = [0.0f64; 2000];
        for (k, gk) in g.iter_mut().enumerate() {
            let s = if (300..600).contains(&k) {
                None
            } else {
                Some(&sp)
            };
            *gk = b.step(&input(&x, &v, s, &f)).autonomy_gain;
        }
        let jmax = cfg.ramp.bounds().jerk;
        for w in g.windows(4) {
            let j = (w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]) / 1e-9;
            assert!(j.abs() <= jmax * (1.0 + 1e-9) + 1e-3, "{j} > {jmax}");
        }
    }

    #[test]
    fn wraps_yaw_error() {
        assert!((wrap_angle(3.0 * core::f64::consts::PI) - core::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
        assert_eq!(wrap_angle(f64::NAN), 0.0);
    }
}
