//! The force pipeline (design §3), run every tick on the raw F/T sample.
//!
//! Symbols: `w = [F, τ]` the raw wrench in the sensor frame, `b` the bias,
//! `m` the tool mass, `c` the tool centre of gravity in the sensor frame,
//! `g = [0, 0, −9.81]` gravity in the world frame, `R` the sensor
//! orientation (sensor → world, from a unit quaternion: the kinematics'
//! `measure`, for the gantry `R_z(ψ)`, for an arm the flange
//! rotation), `h` the tick, `f_c` the low-pass
//! cut-off, `δ_i` the deadband of axis i.
//!
//! 1. **Validity**: a sample with a NaN/Inf component, a component beyond the
//!    sensor range, or the sensor's own fault flag is rejected and counted;
//!    the previous filtered value is held. `K` consecutive rejects (or no
//!    sample for `timeout` ticks) is a fault.
//! 2. **Tare**: `b = mean(w − w_g(R))` over the first `N` valid samples while
//!    the robot holds still; a spread (standard deviation) beyond the limit
//!    means the sensor was not stationary and is a fault.
//! 3. **Tool gravity compensation**: `w_g = [F_g, c × F_g]` with
//!    `F_g = Rᵀ m g`; the compensated wrench is `w − b − w_g(R)`.
//! 4. **Low-pass**: first order, exact discretisation
//!    `y ← y + α (u − y)`, `α = 1 − e^{−2π f_c h}`.
//! 5. **Deadband**: `f' = sign(f) · max(|f| − δ, 0)`, continuous at `|f| = δ`.
//!
//! The output also carries the task-space force `[F_x, F_y, F_z, τ_z]` in the
//! world frame (`R F` and the z component of `R τ`).

use crate::config::{non_negative, positive, ConfigError};
use crate::TaskVector;
use tandem_hal::{Quaternion, Wrench, WrenchSample};

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.81;

/// Configuration of the [`ForcePipeline`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct ForceConfig {
    /// Number N of valid samples averaged for the tare.
    pub tare_samples: u32,
    /// Largest standard deviation of any force component during the tare, N
    /// (torque components use a tenth of it, N·m).
    pub tare_max_spread: f64,
    /// Tool mass m below the sensor, kg (0: no compensation).
    pub tool_mass: f64,
    /// Tool centre of gravity c in the sensor frame, m.
    pub tool_cog: [f64; 3],
    /// Low-pass cut-off f_c, Hz.
    pub cutoff_hz: f64,
    /// Deadband δ per component `[F_x, F_y, F_z, τ_x, τ_y, τ_z]`.
    pub deadband: [f64; 6],
    /// Sensor range per component; a larger magnitude is rejected.
    pub range: [f64; 6],
    /// K: consecutive rejected samples that make a fault.
    pub max_consecutive_rejects: u32,
    /// Ticks without any sample that make a fault.
    pub timeout_ticks: u32,
}

impl Default for ForceConfig {
    fn default() -> Self {
        ForceConfig {
            tare_samples: 200,
            tare_max_spread: 1.0,
            tool_mass: 0.0,
            tool_cog: [0.0; 3],
            cutoff_hz: 30.0,
            deadband: [0.5, 0.5, 0.5, 0.05, 0.05, 0.05],
            range: [400.0, 400.0, 800.0, 30.0, 30.0, 30.0],
            max_consecutive_rejects: 10,
            timeout_ticks: 20,
        }
    }
}

impl ForceConfig {
    /// Check every field.
    pub fn validate(&self, dt: f64) -> Result<(), ConfigError> {
        const DB: [&str; 6] = [
            "force.deadband[fx]",
            "force.deadband[fy]",
            "force.deadband[fz]",
            "force.deadband[tx]",
            "force.deadband[ty]",
            "force.deadband[tz]",
        ];
        const RG: [&str; 6] = [
            "force.range[fx]",
            "force.range[fy]",
            "force.range[fz]",
            "force.range[tx]",
            "force.range[ty]",
            "force.range[tz]",
        ];
        if self.tare_samples == 0 {
            return Err(ConfigError::new("force.tare_samples", "must be >= 1"));
        }
        positive("force.tare_max_spread", self.tare_max_spread)?;
        non_negative("force.tool_mass", self.tool_mass)?;
        if !self.tool_cog.iter().all(|v| v.is_finite()) {
            return Err(ConfigError::new("force.tool_cog", "must be finite"));
        }
        positive("force.cutoff_hz", self.cutoff_hz)?;
        if self.cutoff_hz >= 0.5 / dt {
            return Err(ConfigError::new(
                "force.cutoff_hz",
                "must be below the Nyquist frequency",
            ));
        }
        for (((dbn, db), rgn), rg) in DB
            .iter()
            .zip(self.deadband.iter())
            .zip(RG.iter())
            .zip(self.range.iter())
        {
            non_negative(dbn, *db)?;
            positive(rgn, *rg)?;
        }
        if self.max_consecutive_rejects == 0 {
            return Err(ConfigError::new(
                "force.max_consecutive_rejects",
                "must be >= 1",
            ));
        }
        if self.timeout_ticks == 0 {
            return Err(ConfigError::new("force.timeout_ticks", "must be >= 1"));
        }
        Ok(())
    }
}

/// Why one sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum RejectCause {
    /// A component was NaN or infinite.
    NonFinite,
    /// A component exceeded the sensor range.
    OutOfRange,
    /// The sensor flagged the sample itself.
    SensorFlag,
}

/// What happened to this tick's sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleOutcome {
    /// Accepted and filtered.
    Accepted,
    /// Rejected; the previous filtered value is held.
    Rejected(RejectCause),
    /// No new sample this tick; the previous value is held.
    Missing,
}

/// A pipeline fault (the kernel turns it into a protective stop).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ForceFault {
    /// K consecutive samples were rejected.
    ConsecutiveRejects,
    /// No sample for the timeout.
    Timeout,
    /// The tare saw too much spread.
    TareUnstable,
}

/// The pipeline's output for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceOutput {
    /// Processed wrench in the sensor frame (zero while taring).
    pub wrench: Wrench,
    /// Task-space force `[F_x, F_y, F_z, τ_z]` in the world frame.
    pub task: TaskVector,
    /// What happened to the raw sample.
    pub outcome: SampleOutcome,
    /// True once the tare is complete.
    pub tared: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Idle,
    Taring {
        n: u32,
        sum: [f64; 6],
        sum_sq: [f64; 6],
    },
    Running,
}

/// The force pipeline. Construct with [`ForcePipeline::new`].
#[derive(Debug, Clone)]
pub struct ForcePipeline {
    cfg: ForceConfig,
    alpha: f64,
    phase: Phase,
    bias: [f64; 6],
    filtered: [f64; 6],
    output: [f64; 6],
    consecutive_rejects: u32,
    missing_ticks: u32,
    rejected_total: u32,
    last_raw: Wrench,
}

/// The rotation matrix R (body → world) of a quaternion, normalised first;
/// a zero or non-finite quaternion gives the identity.
pub fn rotation_matrix(q: &Quaternion) -> [[f64; 3]; 3] {
    let n = libm::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
    if !(n.is_finite() && n > 1e-12) {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let (w, x, y, z) = (q.w / n, q.x / n, q.y / n, q.z / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// The quaternion of a rotation by `yaw` about z.
pub fn yaw_quaternion(yaw: f64) -> Quaternion {
    let h = 0.5 * if yaw.is_finite() { yaw } else { 0.0 };
    Quaternion {
        w: libm::cos(h),
        x: 0.0,
        y: 0.0,
        z: libm::sin(h),
    }
}

/// The tool's gravity wrench `[F_g, c × F_g]` in the sensor frame, with
/// `F_g = Rᵀ m g` (design §3 step 2).
pub fn gravity_wrench(mass: f64, cog: &[f64; 3], r: &[[f64; 3]; 3]) -> [f64; 6] {
    let gw = [0.0, 0.0, -mass * GRAVITY];
    // Rᵀ g: column i of R dotted with g.
    let f = [
        r[0][0] * gw[0] + r[1][0] * gw[1] + r[2][0] * gw[2],
        r[0][1] * gw[0] + r[1][1] * gw[1] + r[2][1] * gw[2],
        r[0][2] * gw[0] + r[1][2] * gw[1] + r[2][2] * gw[2],
    ];
    let t = cross(cog, &f);
    [f[0], f[1], f[2], t[0], t[1], t[2]]
}

fn mat_vec(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    let [r0, r1, r2] = r;
    let dot = |row: &[f64; 3]| row[0] * v[0] + row[1] * v[1] + row[2] * v[2];
    [dot(r0), dot(r1), dot(r2)]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The continuous deadband `sign(f) · max(|f| − δ, 0)`.
pub fn deadband(f: f64, delta: f64) -> f64 {
    if f > delta {
        f - delta
    } else if f < -delta {
        f + delta
    } else {
        0.0
    }
}

impl ForcePipeline {
    /// A pipeline for tick `dt`; it starts idle (call [`start_tare`](Self::start_tare)).
    pub fn new(cfg: ForceConfig, dt: f64) -> Result<Self, ConfigError> {
        cfg.validate(dt)?;
        let alpha = 1.0 - libm::exp(-2.0 * core::f64::consts::PI * cfg.cutoff_hz * dt);
        Ok(ForcePipeline {
            cfg,
            alpha,
            phase: Phase::Idle,
            bias: [0.0; 6],
            filtered: [0.0; 6],
            output: [0.0; 6],
            consecutive_rejects: 0,
            missing_ticks: 0,
            rejected_total: 0,
            last_raw: Wrench::ZERO,
        })
    }

    /// Begin (or restart) the tare; the output is zero until it completes.
    pub fn start_tare(&mut self) {
        self.phase = Phase::Taring {
            n: 0,
            sum: [0.0; 6],
            sum_sq: [0.0; 6],
        };
        self.filtered = [0.0; 6];
        self.output = [0.0; 6];
        self.consecutive_rejects = 0;
        self.missing_ticks = 0;
    }

    /// True once the tare is complete.
    pub fn is_tared(&self) -> bool {
        matches!(self.phase, Phase::Running)
    }

    /// The estimated bias b.
    pub fn bias(&self) -> Wrench {
        Wrench::from_array(self.bias)
    }

    /// Samples rejected since construction.
    pub fn rejected_total(&self) -> u32 {
        self.rejected_total
    }

    /// The latest raw wrench that was accepted or rejected (for telemetry).
    pub fn last_raw(&self) -> Wrench {
        self.last_raw
    }

    fn check(&self, s: &WrenchSample) -> Result<[f64; 6], RejectCause> {
        if s.sensor_fault {
            return Err(RejectCause::SensorFlag);
        }
        let w = s.wrench.to_array();
        for (v, r) in w.iter().zip(self.cfg.range.iter()) {
            if !v.is_finite() {
                return Err(RejectCause::NonFinite);
            }
            if v.abs() > *r {
                return Err(RejectCause::OutOfRange);
            }
        }
        Ok(w)
    }

    /// Process this tick's sample (`None`: nothing new arrived) with the
    /// sensor's current orientation (sensor → world).
    pub fn process(
        &mut self,
        sample: Option<&WrenchSample>,
        orientation: &Quaternion,
    ) -> Result<ForceOutput, ForceFault> {
        let r = rotation_matrix(orientation);
        let outcome = match sample {
            None => {
                self.missing_ticks = self.missing_ticks.saturating_add(1);
                if self.missing_ticks >= self.cfg.timeout_ticks
                    && !matches!(self.phase, Phase::Idle)
                {
                    return Err(ForceFault::Timeout);
                }
                SampleOutcome::Missing
            }
            Some(s) => {
                self.missing_ticks = 0;
                self.last_raw = s.wrench;
                match self.check(s) {
                    Err(cause) => {
                        self.rejected_total = self.rejected_total.saturating_add(1);
                        self.consecutive_rejects = self.consecutive_rejects.saturating_add(1);
                        if self.consecutive_rejects >= self.cfg.max_consecutive_rejects {
                            return Err(ForceFault::ConsecutiveRejects);
                        }
                        SampleOutcome::Rejected(cause)
                    }
                    Ok(w) => {
                        self.consecutive_rejects = 0;
                        self.accept(&w, &r)?;
                        SampleOutcome::Accepted
                    }
                }
            }
        };
        Ok(self.output(outcome, &r))
    }

    fn accept(&mut self, w: &[f64; 6], r: &[[f64; 3]; 3]) -> Result<(), ForceFault> {
        let g = gravity_wrench(self.cfg.tool_mass, &self.cfg.tool_cog, r);
        let mut u = [0.0; 6];
        for ((ui, wi), gi) in u.iter_mut().zip(w.iter()).zip(g.iter()) {
            *ui = wi - gi;
        }
        match &mut self.phase {
            Phase::Idle => {}
            Phase::Taring { n, sum, sum_sq } => {
                *n += 1;
                for ((s, q), ui) in sum.iter_mut().zip(sum_sq.iter_mut()).zip(u.iter()) {
                    *s += ui;
                    *q += ui * ui;
                }
                if *n >= self.cfg.tare_samples {
                    let nf = *n as f64;
                    let mut bias = [0.0; 6];
                    for (i, ((b, s), q)) in bias
                        .iter_mut()
                        .zip(sum.iter())
                        .zip(sum_sq.iter())
                        .enumerate()
                    {
                        let mean = s / nf;
                        let var = (q / nf - mean * mean).max(0.0);
                        let limit = if i < 3 {
                            self.cfg.tare_max_spread
                        } else {
                            0.1 * self.cfg.tare_max_spread
                        };
                        if libm::sqrt(var) > limit {
                            self.phase = Phase::Idle;
                            return Err(ForceFault::TareUnstable);
                        }
                        *b = mean;
                    }
                    self.bias = bias;
                    self.filtered = [0.0; 6];
                    self.phase = Phase::Running;
                }
            }
            Phase::Running => {
                let it = self
                    .filtered
                    .iter_mut()
                    .zip(self.output.iter_mut())
                    .zip(u.iter().zip(self.bias.iter()))
                    .zip(self.cfg.deadband.iter());
                for (((f, o), (ui, b)), d) in it {
                    *f += self.alpha * (ui - b - *f);
                    *o = deadband(*f, *d);
                }
            }
        }
        Ok(())
    }

    fn output(&self, outcome: SampleOutcome, r: &[[f64; 3]; 3]) -> ForceOutput {
        let o = &self.output;
        let f = mat_vec(r, [o[0], o[1], o[2]]);
        let t = mat_vec(r, [o[3], o[4], o[5]]);
        let task = [f[0], f[1], f[2], t[2]];
        ForceOutput {
            wrench: Wrench::from_array(*o),
            task,
            outcome,
            tared: self.is_tared(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_hal::Instant;
    const I: Quaternion = Quaternion::IDENTITY;

    fn sample(w: [f64; 6]) -> WrenchSample {
        WrenchSample {
            stamp: Instant(0),
            wrench: Wrench::from_array(w),
            sensor_fault: false,
        }
    }

    fn tared(cfg: ForceConfig, bias: [f64; 6]) -> ForcePipeline {
        let mut p = ForcePipeline::new(cfg, 1e-3).unwrap();
        p.start_tare();
        for _ in 0..cfg.tare_samples {
            p.process(Some(&sample(bias)), &I).unwrap();
        }
        assert!(p.is_tared());
        p
    }

    #[test]
    fn deadband_is_continuous_and_odd() {
        let d = 0.5;
        let mut prev = deadband(-2.0, d);
        let mut f = -2.0;
        while f <= 2.0 {
            let y = deadband(f, d);
            assert!((y - prev).abs() <= 1e-3 + 1e-12, "jump at {f}");
            assert_eq!(deadband(-f, d), -y);
            assert!(y.abs() <= f.abs());
            prev = y;
            f += 1e-3;
        }
        assert_eq!(deadband(0.5, 0.5), 0.0);
        assert!((deadband(0.5 + 1e-9, 0.5) - 1e-9).abs() < 1e-15);
    }

    #[test]
    fn tare_removes_bias_and_tool_weight() {
        let cfg = ForceConfig {
            tool_mass: 2.0,
            tool_cog: [0.0, 0.0, 0.1],
            deadband: [0.0; 6],
            cutoff_hz: 499.0,
            ..ForceConfig::default()
        };
        let bias = [1.0, -2.0, 3.0, 0.1, 0.2, -0.3];
        let g = gravity_wrench(2.0, &[0.0, 0.0, 0.1], &rotation_matrix(&I));
        let mut raw = [0.0; 6];
        for i in 0..6 {
            raw[i] = bias[i] + g[i];
        }
        let mut p = tared(cfg, raw);
        // Constant push of 10 N in x on top: filtered converges to 10.
        raw[0] += 10.0;
        let mut out = p.process(Some(&sample(raw)), &I).unwrap();
        for _ in 0..200 {
            out = p.process(Some(&sample(raw)), &I).unwrap();
        }
        assert!((out.wrench.force[0] - 10.0).abs() < 1e-9);
        assert!(out.wrench.force[2].abs() < 1e-9);
        assert!((out.task[0] - 10.0).abs() < 1e-9);
    }

    #[test]
    fn low_pass_matches_first_order_step_response() {
        let cfg = ForceConfig {
            deadband: [0.0; 6],
            cutoff_hz: 10.0,
            ..ForceConfig::default()
        };
        let mut p = tared(cfg, [0.0; 6]);
        let tau = 1.0 / (2.0 * core::f64::consts::PI * 10.0);
        for k in 1..=100 {
            let out = p
                .process(Some(&sample([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])), &I)
                .unwrap();
            let t = k as f64 * 1e-3;
            let exact = 1.0 - (-t / tau).exp();
            assert!((out.wrench.force[0] - exact).abs() < 1e-12, "k={k}");
        }
    }

    #[test]
    fn task_force_rotates_with_yaw() {
        let cfg = ForceConfig {
            deadband: [0.0; 6],
            cutoff_hz: 499.0,
            ..ForceConfig::default()
        };
        let mut p = tared(cfg, [0.0; 6]);
        let yaw = yaw_quaternion(core::f64::consts::FRAC_PI_2);
        let mut out = p
            .process(Some(&sample([5.0, 0.0, 0.0, 0.0, 0.0, 1.0])), &yaw)
            .unwrap();
        for _ in 0..100 {
            out = p
                .process(Some(&sample([5.0, 0.0, 0.0, 0.0, 0.0, 1.0])), &yaw)
                .unwrap();
        }
        assert!(out.task[0].abs() < 1e-9);
        assert!((out.task[1] - 5.0).abs() < 1e-9);
        assert!((out.task[3] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn gravity_compensation_follows_a_tilt() {
        // Tared level, then tilted 90° about x: the 2 kg tool's weight moves
        // from sensor −z to sensor −y... and the pipeline must remove it.
        let (m, c) = (2.0, [0.0, 0.0, 0.1]);
        let cfg = ForceConfig {
            tool_mass: m,
            tool_cog: c,
            deadband: [0.0; 6],
            cutoff_hz: 499.0,
            ..ForceConfig::default()
        };
        let level = rotation_matrix(&I);
        let g0 = gravity_wrench(m, &c, &level);
        let mut p = tared(cfg, g0);
        let h = core::f64::consts::FRAC_PI_4;
        let tilt = Quaternion {
            w: libm::cos(h),
            x: libm::sin(h),
            y: 0.0,
            z: 0.0,
        };
        let g1 = gravity_wrench(m, &c, &rotation_matrix(&tilt));
        // Independent check of the statics: R_x(90°)ᵀ (0,0,−mg) = (0, −mg, 0).
        assert!((g1[1] + m * GRAVITY).abs() < 1e-9 && g1[2].abs() < 1e-9);
        // torque c × F = (0,0,0.1) × (0,−mg,0) = (0.1 mg, 0, 0)
        assert!((g1[3] - 0.1 * m * GRAVITY).abs() < 1e-9);
        let mut out = p.process(Some(&sample(g1)), &tilt).unwrap();
        for _ in 0..50 {
            out = p.process(Some(&sample(g1)), &tilt).unwrap();
        }
        for v in out.wrench.to_array() {
            assert!(v.abs() < 1e-9, "{:?}", out.wrench);
        }
    }

    #[test]
    fn rejects_hold_previous_value_then_fault() {
        let cfg = ForceConfig {
            deadband: [0.0; 6],
            max_consecutive_rejects: 3,
            ..ForceConfig::default()
        };
        let mut p = tared(cfg, [0.0; 6]);
        let mut last = p
            .process(Some(&sample([4.0, 0.0, 0.0, 0.0, 0.0, 0.0])), &I)
            .unwrap();
        for _ in 0..50 {
            last = p
                .process(Some(&sample([4.0, 0.0, 0.0, 0.0, 0.0, 0.0])), &I)
                .unwrap();
        }
        let nan = p
            .process(Some(&sample([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0])), &I)
            .unwrap();
        assert_eq!(nan.outcome, SampleOutcome::Rejected(RejectCause::NonFinite));
        assert_eq!(nan.wrench, last.wrench);
        let big = p
            .process(Some(&sample([1e6, 0.0, 0.0, 0.0, 0.0, 0.0])), &I)
            .unwrap();
        assert_eq!(
            big.outcome,
            SampleOutcome::Rejected(RejectCause::OutOfRange)
        );
        assert_eq!(
            p.process(Some(&sample([f64::INFINITY; 6])), &I),
            Err(ForceFault::ConsecutiveRejects)
        );
        assert_eq!(p.rejected_total(), 3);
    }

    #[test]
    fn a_good_sample_resets_the_reject_run() {
        let cfg = ForceConfig {
            max_consecutive_rejects: 2,
            ..ForceConfig::default()
        };
        let mut p = tared(cfg, [0.0; 6]);
        for _ in 0..10 {
            assert!(p.process(Some(&sample([f64::NAN; 6])), &I).is_ok());
            assert!(p.process(Some(&sample([0.0; 6])), &I).is_ok());
        }
    }

    #[test]
    fn timeout_and_unstable_tare() {
        let cfg = ForceConfig {
            timeout_ticks: 5,
            ..ForceConfig::default()
        };
        let mut p = tared(cfg, [0.0; 6]);
        for _ in 0..4 {
            assert!(p.process(None, &I).is_ok());
        }
        assert_eq!(p.process(None, &I), Err(ForceFault::Timeout));

        let mut p = ForcePipeline::new(
            ForceConfig {
                tare_samples: 10,
                ..ForceConfig::default()
            },
            1e-3,
        )
        .unwrap();
        p.start_tare();
        let mut r = Ok(());
        for k in 0..10 {
            let f = if k % 2 == 0 { 5.0 } else { -5.0 };
            r = p
                .process(Some(&sample([f, 0.0, 0.0, 0.0, 0.0, 0.0])), &I)
                .map(|_| ());
        }
        assert_eq!(r, Err(ForceFault::TareUnstable));
    }

    #[test]
    fn config_errors_name_the_field() {
        let bad = ForceConfig {
            cutoff_hz: 600.0,
            ..ForceConfig::default()
        };
        assert_eq!(
            ForcePipeline::new(bad, 1e-3).unwrap_err().field,
            "force.cutoff_hz"
        );
        let mut bad = ForceConfig::default();
        bad.deadband[4] = -1.0;
        assert_eq!(
            ForcePipeline::new(bad, 1e-3).unwrap_err().field,
            "force.deadband[ty]"
        );
    }
}
