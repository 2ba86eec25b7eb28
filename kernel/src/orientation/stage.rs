//! The orientation stage of the 1 kHz tick: the 6-D task space of a serial
//! arm (design §14).
//!
//! With [`OrientationConfig::enabled`] (only for a kinematics that
//! declares [`Kinematics::ORIENTATION`](crate::kinematics::Kinematics::ORIENTATION),
//! i.e. an arm) the executive runs, after the 4-axis chain, one step of
//! this stage per tick. Symbols (those of [`orientation`](super)):
//!
//! - `R_s` — the F/T sensor's orientation (sensor → world,
//!   [`Kinematics::measure`](crate::kinematics::Kinematics::measure)),
//!   `τ_s` the processed sensor-frame torque of the force pipeline (zero
//!   until tared), `τ_w = R_s τ_s` the human's torque in the world frame;
//! - `q_c`, `ω_c` — the commanded flange orientation and its **body-frame**
//!   angular velocity (the frame of `q_c`); `R_c = R(q_c)`;
//! - `g_f` — the trust gate's follower gain (1 without `trust_gating`).
//!
//! One tick of length h while the kernel is Active:
//!
//! ```text
//! τ'  = limit_torque(τ_w)              ‖τ'‖ ≤ τ_max; ‖τ_w‖ > τ_trip → protective stop
//! τ_b = R_cᵀ (τ' + τ_a)                the torque in the body frame of q_c
//! ω_d = g_f · ω⁺                       ω⁺: one step of M ω̇ + D ω + K θ = τ_b from (q_c, ω_c)
//! ω_c ← AngularLimiter::step(ω_d)      ‖ω‖, ‖α‖, jerk within the angular limits
//! q_c ← q_c ⊗ exp(ω_c h)               (orientation::integrate)
//! ```
//!
//! `τ_a` is the autonomous torque toward the orientation setpoint
//! ([`super::blend`], (O3)), scaled by the translational blender's
//! autonomy gain g_a; it is zero (not computed) until a plan in layout 3
//! was applied since the enable ([`super::setpoint`]). The stage owns the
//! setpoint source and re-bases it in [`OrientationStage::follow`].
//!
//! The torque limits act on the norm, so limiting in the world frame and
//! in the body frame is the same. `K θ` pulls toward the rest orientation,
//! which is the flange's at the enable (the last orientation followed
//! before Active). In Hold and in Fault (a protective stop) the limiter is
//! stepped with `stop`: ω_c brakes to zero within the limits, q_c keeps
//! integrating it. In every state a torque above the trip (or a non-finite
//! one) stops the kernel with [`Reason::ForceLimit`](crate::Reason::ForceLimit),
//! and the stage brakes from that same tick. Before Active (Init, Taring,
//! Ready, and after a reset) q_c follows the measured flange orientation
//! and ω_c = 0, as the arm's joints follow the measured ones.
//!
//! The arm receives `(q_c, R_c ω_c)` — the angular velocity **in the world
//! frame** ([`OrientationCommand`]) — before its joint command and
//! regulates its flange orientation to q_c with ω_c as the feed-forward
//! ([`ArmKinematics`](crate::kinematics::ArmKinematics)). The 4-axis chain
//! no longer owns the yaw: the executive feeds it the human force with its
//! τ_z component zeroed, so the yaw axis holds, and the arm ignores the
//! commanded yaw.

use super::admittance::{AxisFields, RotationalAdmittance, RotationalAdmittanceConfig};
use super::blend::OrientationBlendConfig;
use super::limits::{AngularCommand, AngularLimiter, AngularLimits, LimitFields, LimitedTorque};
use super::setpoint::{OrientationPlan, OrientationSetpoint, OrientationSetpointConfig};
use super::{integrate, Orientation, Vec3};
use crate::config::ConfigError;

/// Configuration of the orientation stage (design §14).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct OrientationConfig {
    /// Run the stage: the 6-D task space. Only for a kinematics with
    /// orientation (an arm); the gantry refuses it. Default false: the
    /// 4-axis task space `[x, y, z, ψ]`, exactly as without the stage.
    pub enabled: bool,
    /// The rotational admittance, per body axis.
    pub admittance: RotationalAdmittanceConfig,
    /// The angular limits (velocity, acceleration, jerk, torque, trip).
    pub limits: AngularLimits,
    /// The orientation setpoints (plans in layout 3): limits per component
    /// of the rotation vector, the horizon.
    pub setpoint: OrientationSetpointConfig,
    /// The autonomous torque's gains.
    pub blend: OrientationBlendConfig,
}

const ADMITTANCE_FIELDS: [AxisFields; 3] = [
    AxisFields {
        mass: "orientation.admittance.mass[x]",
        damping: "orientation.admittance.damping[x]",
        stiffness: "orientation.admittance.stiffness[x]",
        dt: "orientation.admittance.dt",
    },
    AxisFields {
        mass: "orientation.admittance.mass[y]",
        damping: "orientation.admittance.damping[y]",
        stiffness: "orientation.admittance.stiffness[y]",
        dt: "orientation.admittance.dt",
    },
    AxisFields {
        mass: "orientation.admittance.mass[z]",
        damping: "orientation.admittance.damping[z]",
        stiffness: "orientation.admittance.stiffness[z]",
        dt: "orientation.admittance.dt",
    },
];

const LIMIT_FIELDS: LimitFields = LimitFields {
    max_velocity: "orientation.limits.max_velocity",
    max_acceleration: "orientation.limits.max_acceleration",
    max_jerk: "orientation.limits.max_jerk",
    max_torque: "orientation.limits.max_torque",
    trip_torque: "orientation.limits.trip_torque",
    dt: "orientation.limits.dt",
};

/// The commanded flange orientation handed to the kinematics
/// ([`Kinematics::set_orientation_command`](crate::kinematics::Kinematics::set_orientation_command)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationCommand {
    /// q_c (flange → world).
    pub orientation: Orientation,
    /// The commanded angular velocity R_c ω_c, **world frame** (rad/s),
    /// constant over the tick that ends at `orientation`.
    pub angular_velocity: Vec3,
}

/// The orientation stage: the rotational admittance, the angular limiter
/// and the commanded state (q_c, ω_c). Construct with
/// [`OrientationStage::new`].
#[derive(Debug, Clone)]
pub struct OrientationStage {
    admittance: RotationalAdmittance,
    limiter: AngularLimiter,
    h: f64,
    orientation: Orientation,
    /// ω_c, body frame.
    omega: Vec3,
    last: AngularCommand,
    torque: LimitedTorque,
    setpoint: OrientationSetpoint,
    blend: OrientationBlendConfig,
    /// τ_a of the last step, world frame.
    autonomous: Vec3,
}

impl OrientationStage {
    /// Validate `cfg` for tick `h`; errors name the field
    /// (`orientation.admittance.mass[y]`, `orientation.limits.max_velocity`,
    /// `orientation.setpoint.max_horizon`, `orientation.blend.kp`, …).
    pub fn new(cfg: &OrientationConfig, h: f64) -> Result<Self, ConfigError> {
        let admittance = RotationalAdmittance::with_fields(&cfg.admittance, h, &ADMITTANCE_FIELDS)?;
        let limiter = AngularLimiter::with_fields(cfg.limits, h, &LIMIT_FIELDS)?;
        let setpoint = OrientationSetpoint::new(&cfg.setpoint)?;
        cfg.blend.validate()?;
        Ok(OrientationStage {
            admittance,
            limiter,
            h,
            orientation: Orientation::identity(),
            omega: Vec3::zeros(),
            last: AngularCommand::default(),
            torque: LimitedTorque::default(),
            setpoint,
            blend: cfg.blend,
            autonomous: Vec3::zeros(),
        })
    }

    /// Follow the measured orientation (before Active): q_c = `measured`,
    /// ω_c = 0, the limiter at rest, the rest orientation `measured`, and
    /// the orientation setpoint re-based there (q_ref = `measured`, φ = 0
    /// at rest; a running plan dropped, a staged one kept). A non-finite
    /// quaternion is ignored.
    pub fn follow(&mut self, measured: &Orientation) {
        if !measured.coords.iter().all(|v| v.is_finite()) {
            return;
        }
        self.orientation = *measured;
        self.omega = Vec3::zeros();
        self.limiter.reset();
        self.last = AngularCommand::default();
        self.torque = LimitedTorque::default();
        let _ = self.admittance.set_rest(*measured);
        let _ = self.admittance.set_state(*measured, Vec3::zeros());
        self.setpoint.rebase(measured);
        self.autonomous = Vec3::zeros();
    }

    /// The world torque limited ([`AngularLimiter::limit_torque`]); its
    /// `trip` asks for a protective stop. Kept for [`step`](Self::step)
    /// and [`torque`](Self::torque).
    pub fn limit_torque(&mut self, tau_world: &Vec3) -> LimitedTorque {
        self.torque = self.limiter.limit_torque(tau_world);
        self.torque
    }

    /// One tick (see the module doc): the admittance under the limited
    /// world torque of [`limit_torque`](Self::limit_torque) in this tick's
    /// body frame, its ω scaled by the follower gain `gain` (outside
    /// [0, 1] or not finite: 0), limited (braking to rest when `stop`),
    /// and q_c integrated over the tick.
    pub fn step(&mut self, gain: f64, stop: bool) -> AngularCommand {
        self.step_blended(gain, 0.0, 0.0, stop)
    }

    /// One tick with the autonomous torque: as [`step`](Self::step), with
    /// τ_a (O3) of the orientation setpoint sampled `phase_dt` s after its
    /// last 200 Hz step, at autonomy gain `autonomy_gain`, added to the
    /// limited human torque. Without a setpoint or with g_a = 0 it is
    /// [`step`](Self::step) exactly.
    pub fn step_blended(
        &mut self,
        gain: f64,
        autonomy_gain: f64,
        phase_dt: f64,
        stop: bool,
    ) -> AngularCommand {
        self.autonomous = Vec3::zeros();
        let demand = if stop {
            Vec3::zeros()
        } else {
            let gain = if gain.is_finite() && (0.0..=1.0).contains(&gain) {
                gain
            } else {
                0.0
            };
            let mut tau_world = self.torque.torque;
            if autonomy_gain > 0.0 {
                if let Some(d) = self.setpoint.sample(phase_dt) {
                    let omega_world = self.orientation.transform_vector(&self.omega);
                    self.autonomous = self.blend.autonomous_torque(
                        autonomy_gain,
                        &d.orientation,
                        &d.angular_velocity,
                        &self.orientation,
                        &omega_world,
                    );
                    tau_world += self.autonomous;
                }
            }
            let tau_body = self.orientation.inverse_transform_vector(&tau_world);
            match self.admittance.set_state(self.orientation, self.omega) {
                Ok(()) => self.admittance.step(&tau_body).state.angular_velocity * gain,
                Err(_) => Vec3::zeros(),
            }
        };
        let cmd = self.limiter.step(&demand, stop);
        if let Ok(q) = integrate(&self.orientation, &cmd.velocity, self.h) {
            self.orientation = q;
        }
        self.omega = cmd.velocity;
        self.last = cmd;
        cmd
    }

    /// The command for the kinematics: q_c and the world-frame R_c ω_c.
    pub fn command(&self) -> OrientationCommand {
        OrientationCommand {
            orientation: self.orientation,
            angular_velocity: self.orientation.transform_vector(&self.omega),
        }
    }

    /// q_c.
    pub fn orientation(&self) -> &Orientation {
        &self.orientation
    }

    /// ω_c, body frame (rad/s).
    pub fn angular_velocity(&self) -> Vec3 {
        self.omega
    }

    /// The limiter's output of the last step (ω, α, its
    /// [`angular_flag`](super::limits::angular_flag) bits).
    pub fn last(&self) -> &AngularCommand {
        &self.last
    }

    /// The last limited torque (world frame) and its flags.
    pub fn torque(&self) -> &LimitedTorque {
        &self.torque
    }

    /// The angular limits.
    pub fn limits(&self) -> &AngularLimits {
        self.limiter.config()
    }

    /// The orientation setpoint (q_ref, φ_d, q_d, ω_d).
    pub fn setpoint(&self) -> &OrientationSetpoint {
        &self.setpoint
    }

    /// τ_a of the last step (world frame, N·m; zero without a setpoint).
    pub fn autonomous_torque(&self) -> Vec3 {
        self.autonomous
    }

    /// Decode and check a layout-3 plan without staging it
    /// ([`OrientationSetpoint::decode`]).
    pub fn decode_plan(
        &self,
        msg: &tandem_hal::msg::PlannerMessage,
    ) -> Result<Option<OrientationPlan>, crate::trajectory::PlanError> {
        self.setpoint.decode(msg)
    }

    /// Stage a decoded orientation plan for the next setpoint step.
    pub fn stage_plan(&mut self, plan: OrientationPlan) {
        self.setpoint.stage(plan);
    }

    /// The setpoint's 200 Hz step ([`OrientationSetpoint::step`]).
    pub fn step_setpoint(&mut self) -> crate::trajectory::PlanEvent {
        self.setpoint.step()
    }

    /// Stop the setpoint (Fault; [`OrientationSetpoint::stop`]).
    pub fn stop_setpoint(&mut self) {
        self.setpoint.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::admittance::AxisAdmittance;
    use crate::orientation::exp;

    const H: f64 = 1e-3;

    fn stage() -> OrientationStage {
        let cfg = OrientationConfig {
            enabled: true,
            limits: AngularLimits {
                max_velocity: 10.0,
                max_acceleration: 1e3,
                max_jerk: 1e7,
                ..AngularLimits::default()
            },
            ..OrientationConfig::default()
        };
        OrientationStage::new(&cfg, H).unwrap()
    }

    #[test]
    fn errors_name_the_orientation_fields() {
        let mut cfg = OrientationConfig::default();
        cfg.admittance.axes[1] = AxisAdmittance::mass_damper(0.0, 1.0);
        assert_eq!(
            OrientationStage::new(&cfg, H).unwrap_err().field,
            "orientation.admittance.mass[y]"
        );
        let mut cfg = OrientationConfig::default();
        cfg.limits.trip_torque = 1.0;
        assert_eq!(
            OrientationStage::new(&cfg, H).unwrap_err().field,
            "orientation.limits.trip_torque"
        );
        assert_eq!(
            OrientationStage::new(&OrientationConfig::default(), 0.0)
                .unwrap_err()
                .field,
            "orientation.admittance.dt"
        );
    }

    /// The world torque goes through the body frame of q_c: with isotropic
    /// gains and K = 0 the world ω is that of M ω̇ + D ω = τ_w, whatever
    /// q_c (exact ZOH: ω_1 = (τ/D)(1 − e^{−hD/M})); the gain scales it.
    #[test]
    fn world_torque_body_frame_and_gain() {
        let (m, d) = (0.5, 2.0);
        let omega1 = |tau: f64| tau / d * (1.0 - libm::exp(-H * d / m));
        let tau_w = Vec3::new(0.3, -0.4, 0.2);
        for q0 in [
            Orientation::identity(),
            exp(&Vec3::new(2.9, 0.1, -0.4)).unwrap(),
        ] {
            for gain in [1.0, 0.5, 0.0] {
                let mut s = stage();
                s.follow(&q0);
                assert!(!s.limit_torque(&tau_w).trip);
                s.step(gain, false);
                let w = s.command().angular_velocity;
                let want = tau_w * (gain * omega1(1.0));
                assert!((w - want).norm() < 1e-15, "{w} vs {want}");
                // q_c moved by exp(ω_w h) in the world frame.
                let moved = exp(&(w * H)).unwrap() * q0;
                assert!(s.orientation().angle_to(&moved) < 1e-15);
            }
        }
        // Stop: no demand, the limiter brakes (from rest it stays).
        let mut s = stage();
        s.limit_torque(&tau_w);
        s.step(1.0, true);
        assert_eq!(s.angular_velocity(), Vec3::zeros());
        // A gain out of range holds.
        let mut s = stage();
        s.limit_torque(&tau_w);
        s.step(f64::NAN, false);
        assert_eq!(s.angular_velocity(), Vec3::zeros());
    }

    /// Without an orientation plan τ_a is not computed: `step_blended` at
    /// g_a = 1 is `step` bit for bit, under a torque that turns q_c away
    /// from the re-base orientation. With a plan it is not.
    #[test]
    fn no_plan_no_autonomous_torque() {
        use tandem_hal::msg::{constraint_kind, plan_layout, PlannerMessage};
        let q0 = exp(&Vec3::new(0.2, -0.1, 0.4)).unwrap();
        let (mut a, mut b) = (stage(), stage());
        a.follow(&q0);
        b.follow(&q0);
        let tau = Vec3::new(0.5, 0.2, -0.3);
        for _ in 0..300 {
            a.limit_torque(&tau);
            b.limit_torque(&tau);
            a.step(1.0, false);
            b.step_blended(1.0, 1.0, 0.0, false);
            assert_eq!(a.command(), b.command());
            assert_eq!(b.autonomous_torque(), Vec3::zeros());
        }
        let mut m = PlannerMessage {
            layout: plan_layout::ORIENTATION,
            n_dofs: 3,
            n_constraints: 1,
            ..PlannerMessage::default()
        };
        m.constraints[0].time = 1.0;
        m.constraints[0].kind = [constraint_kind::FULL; 8];
        m.constraints[0].kind[3..].fill(constraint_kind::FREE);
        let plan = b.decode_plan(&m).unwrap().unwrap();
        b.stage_plan(plan);
        b.step_setpoint();
        a.limit_torque(&tau);
        b.limit_torque(&tau);
        a.step(1.0, false);
        b.step_blended(1.0, 1.0, 0.0, false);
        assert!(b.autonomous_torque().norm() > 0.0);
        assert_ne!(a.command(), b.command());
    }

    #[test]
    fn trip_and_follow() {
        let mut s = stage();
        let t = s.limit_torque(&Vec3::new(0.0, 16.0, 0.0));
        assert!(t.trip);
        assert!((t.torque.norm() - 10.0).abs() < 1e-12);
        assert!(s.limit_torque(&Vec3::new(f64::NAN, 0.0, 0.0)).trip);
        let q = exp(&Vec3::new(0.1, 0.2, 0.3)).unwrap();
        s.limit_torque(&Vec3::new(1.0, 0.0, 0.0));
        s.step(1.0, false);
        s.follow(&q);
        assert_eq!(s.orientation(), &q);
        assert_eq!(s.angular_velocity(), Vec3::zeros());
        assert_eq!(s.torque().torque, Vec3::zeros());
    }
}
