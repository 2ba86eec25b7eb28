//! Differential inverse kinematics by damped least squares (design §13).
//!
//! One [`Dls::step`] turns a flange twist ẋ = [v; ω] (base coordinates,
//! the rows of the [`Jacobian`](super::jacobian::Jacobian)) into a joint velocity q̇ and the next
//! commanded position q + q̇ Δt:
//!
//! 1. **Damping.** w = √det(J Jᵀ) is Yoshikawa's manipulability (for six
//!    joints |det J|). Away from singularities (w ≥ w₀) λ² = 0; below,
//!    λ² = λ_max² (1 − (w/w₀)²), the manipulability-based damping of
//!    Nakamura & Hanafusa (1986) in the form used by Chiaverini et al.
//!    (1994). J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (one 6 × 6 Cholesky factorisation).
//! 2. **Null space** (only for N > 6, the redundant arm):
//!    q̇ = q̇₀ + J⁺ (ẋ − J q̇₀) with the secondary motion q̇₀. Its regular
//!    part is q̇_c = −k_jl ∇H(q) + k_p (q_pref − q), H the joint-limit
//!    measure Σ rᵢ² / (4 (q_max,i − qᵢ)(qᵢ − q_min,i)) of Chan & Dubey (1995)
//!    (rᵢ = q_max,i − q_min,i), each component saturated at a quarter of the
//!    joint's speed limit (a gentle motion the partner does not feel as the
//!    arm's own). Below w₁ it blends towards the manipulability gradient
//!    (Yoshikawa, 1985): q̇₀ = (1 − σ) q̇_c + σ q̇_w, q̇_w = k_w ∇w(q) scaled as
//!    a whole (direction kept) into the same caps, ∇w analytic
//!    ([`super::manipulability`], from the unshifted factor of step 1).
//!    σ(w) = 1 for w ≤ w₀, σ = t² (3 − 2t) with t = (w₁ − w)/(w₁ − w₀)
//!    between, 0 for w ≥ w₁ (continuous with a continuous slope, so
//!    switching it on does not jolt the self-motion). At w ≤ w₀ only q̇_w
//!    acts, and q̇_w ∥ ∇w makes dw/dt = ∇wᵀ (I − J⁺J) q̇_w ≥ 0 to first
//!    order (I − J⁺J is positive semidefinite, damped or not): the
//!    self-motion cannot take w further down. (A sum q̇_c + k_w ∇w did not
//!    do it: the saturated joint-limit term and the per-component clamp
//!    swallowed and turned the gradient.) Above w₁, the regular regime,
//!    nothing is computed and the step is exactly the step without the
//!    term; where J Jᵀ is numerically singular (no factor) it is left out.
//!    With six joints q̇ = J⁺ ẋ.
//! 3. **Position limits by saturation.** Each joint has the speed box
//!    lᵢ ≤ q̇ᵢ ≤ hᵢ, hᵢ = min(v_max, (q_max − q)/Δt, √(2 a_max (q_max − q)))
//!    (lᵢ the mirror image), which always contains 0. A joint whose
//!    solution crosses a position-type bound (the second or third term) is
//!    held at that bound and the task is solved again by the other joints
//!    (J with that column zeroed, ẋ less the held joint's share; one joint
//!    per round, the worst first; reported in [`DlsStep::held`]) — a
//!    simplified form of the saturation in the null space of Flacco, De
//!    Luca & Khatib (2012). A redundant arm keeps the full task while one
//!    joint rests at its limit; a six-joint arm loses the direction that
//!    joint served and keeps the rest (damped least squares on the others).
//! 4. **Speed limits, direction kept.** q̇ is scaled by the largest
//!    s ∈ [0, 1] that puts it in the box, so the flange keeps its direction
//!    of motion and only slows down.
//! 5. **Acceleration limits, direction kept.** The change Δ = s q̇ − q̇_prev
//!    is scaled by the largest r ∈ [0, 1] with |r Δᵢ| ≤ a_max,i Δt.
//! 6. **Hard limits last.** The result is clamped into the box of step 3
//!    (the joints where this changed it are reported in
//!    [`DlsStep::overridden`]: there the acceleration limit gave way to the
//!    position or speed limit), and q + q̇ Δt is clamped into the position
//!    limits.
//!
//! So the commanded q is always within its limits, |q̇| ≤ v_max always,
//! and both are finite or the step is an error; the result says what
//! happened ([`DlsStep`]). The input q must be within the limits (feed the
//! previous step's commanded q back).

use super::chain::ArmError;
use super::chain::{Chain, ChainError, JointLimits};
use super::forward::Pose;
use super::manipulability::{cholesky6, gradient, outer_sum, solve6, Chol6};
use crate::num::clamp;

/// Settings of the damped least squares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DlsConfig<const N: usize> {
    /// w₀ > 0: below this manipulability the damping starts.
    pub manipulability_threshold: f64,
    /// λ_max > 0: the damping at w = 0.
    pub max_damping: f64,
    /// k_jl ≥ 0: gain of the joint-limit avoidance in the null space, 1/s.
    pub joint_limit_gain: f64,
    /// k_p ≥ 0: gain towards the preferred posture in the null space, 1/s.
    pub posture_gain: f64,
    /// q_pref: the preferred posture (within the joint limits), rad.
    pub preferred_posture: [f64; N],
    /// k_w ≥ 0: gain of the manipulability gradient in the null space,
    /// q̇_w = k_w ∇w before its scaling into the caps (rad/s per unit of
    /// ∇w; 0 turns the term off). See [`Dls::step`], step 2.
    pub manipulability_gain: f64,
    /// w₁ > w₀: the gradient term acts below this manipulability, fully
    /// from w₀ down (σ of [`Dls::step`], step 2).
    pub manipulability_band: f64,
}

/// Which term of a joint's speed box (step 3 of [`Dls::step`]) binds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpeedBound {
    /// The joint's speed limit v_max.
    Velocity,
    /// Reaching the position limit within this step.
    Position,
    /// Stopping before the position limit at a_max (√(2 a_max d)).
    Braking,
}

/// How close to a singularity the step was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Conditioning {
    /// w ≥ w₀: no damping, J q̇ = ẋ up to rounding unless limits bound.
    Regular,
    /// 0 < w < w₀: damped, λ² > 0.
    NearSingular,
    /// J Jᵀ is numerically singular (its Cholesky factorisation failed;
    /// w is reported as 0): damped with λ_max.
    Singular,
}

/// The result of one [`Dls::step`]: the command and exactly what shaped it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DlsStep<const N: usize> {
    /// The next commanded joint positions, within the limits, rad.
    pub q: [f64; N],
    /// The commanded joint velocity, |q̇ᵢ| ≤ v_max,i, rad/s.
    pub qd: [f64; N],
    /// The flange pose at the input q.
    pub pose: Pose,
    /// w = √det(J Jᵀ) at the input q (0 when [`Conditioning::Singular`]).
    pub manipulability: f64,
    /// λ² used.
    pub damping: f64,
    /// Regular, near-singular or singular.
    pub conditioning: Conditioning,
    /// Bit i set: joint i would have crossed its position bound (reaching
    /// the limit, or braking before it) and was held at that bound while
    /// the other joints took the task (step 3).
    pub held: u32,
    /// s of step 4 (1: the speed bounds did not bind).
    pub velocity_scale: f64,
    /// The joint and the bound that set s < 1.
    pub velocity_limited_by: Option<(usize, SpeedBound)>,
    /// r of step 5 (1: the acceleration limits did not bind).
    pub acceleration_scale: f64,
    /// The joint that set r < 1.
    pub acceleration_limited_by: Option<usize>,
    /// Bit i set: joint i's velocity was clamped in step 6, its
    /// acceleration limit exceeded to keep the position or speed limit.
    pub overridden: u32,
    /// ‖(J q̇ − ẋ)_linear‖, m/s: how far the command misses the linear twist.
    pub linear_residual: f64,
    /// ‖(J q̇ − ẋ)_angular‖, rad/s.
    pub angular_residual: f64,
}

/// The damped-least-squares differential IK of a chain. Construct with
/// [`Dls::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dls<const N: usize> {
    chain: Chain<N>,
    cfg: DlsConfig<N>,
    /// v_max² / (2 a_max) per joint: the stopping distance at full speed.
    braking_distance: [f64; N],
    /// The secondary motion's constants per joint.
    secondary: [Secondary; N],
}

fn check_non_negative(field: &'static str, v: f64) -> Result<(), ChainError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ChainError {
            joint: None,
            field,
            problem: "must be finite and >= 0",
        })
    }
}

fn check_finite_input<const M: usize>(input: &'static str, v: &[f64; M]) -> Result<(), ArmError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(ArmError::NonFinite { input, index }),
        None => Ok(()),
    }
}

/// Per-joint constants of the secondary motion, from [`Dls::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Secondary {
    /// (q_max + q_min) / 2.
    mid: f64,
    /// k_jl r² / 2: −k_jl ∂H/∂q = −k_jl (r²/2)(q − mid) / (d₊ d₋)².
    gain: f64,
    /// 10⁻³ r: the floor of the distances to the limits (finite at them).
    floor: f64,
    /// A quarter of the speed limit.
    cap: f64,
}

impl Secondary {
    fn new(l: &JointLimits, joint_limit_gain: f64) -> Self {
        let r = l.position_max - l.position_min;
        Secondary {
            mid: 0.5 * (l.position_max + l.position_min),
            gain: 0.5 * joint_limit_gain * r * r,
            floor: 1e-3 * r,
            cap: 0.25 * l.velocity_max,
        }
    }
}

impl<const N: usize> Dls<N> {
    /// Check the settings against the chain: w₀ and λ_max finite and > 0,
    /// the gains finite and ≥ 0, w₁ finite and > w₀, the preferred posture
    /// within the limits.
    pub fn new(chain: Chain<N>, cfg: DlsConfig<N>) -> Result<Self, ChainError> {
        for (field, v) in [
            ("dls.manipulability_threshold", cfg.manipulability_threshold),
            ("dls.max_damping", cfg.max_damping),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ChainError {
                    joint: None,
                    field,
                    problem: "must be finite and > 0",
                });
            }
        }
        check_non_negative("dls.joint_limit_gain", cfg.joint_limit_gain)?;
        check_non_negative("dls.posture_gain", cfg.posture_gain)?;
        check_non_negative("dls.manipulability_gain", cfg.manipulability_gain)?;
        if !(cfg.manipulability_band.is_finite()
            && cfg.manipulability_band > cfg.manipulability_threshold)
        {
            return Err(ChainError {
                joint: None,
                field: "dls.manipulability_band",
                problem: "must be finite and > dls.manipulability_threshold",
            });
        }
        if let Some(j) = chain.outside_limits(&cfg.preferred_posture) {
            return Err(ChainError {
                joint: Some(j),
                field: "dls.preferred_posture",
                problem: "must be finite and within the joint's position limits",
            });
        }
        let mut braking_distance = [0.0; N];
        for (b, l) in braking_distance.iter_mut().zip(chain.limits().iter()) {
            *b = l.velocity_max * l.velocity_max / (2.0 * l.acceleration_max);
        }
        let mut secondary = [Secondary::new(&JointLimits::symmetric(1.0, 1.0, 1.0), 0.0); N];
        for (c, l) in secondary.iter_mut().zip(chain.limits().iter()) {
            *c = Secondary::new(l, cfg.joint_limit_gain);
        }
        Ok(Dls {
            chain,
            cfg,
            braking_distance,
            secondary,
        })
    }

    /// The chain.
    pub fn chain(&self) -> &Chain<N> {
        &self.chain
    }

    /// The settings.
    pub fn config(&self) -> &DlsConfig<N> {
        &self.cfg
    }

    /// σ(w) of step 2: 1 up to w₀, a smooth step down to 0 at w₁.
    fn activation(&self, w: f64) -> f64 {
        let (w0, w1) = (
            self.cfg.manipulability_threshold,
            self.cfg.manipulability_band,
        );
        if w >= w1 {
            0.0
        } else if w <= w0 {
            1.0
        } else {
            let t = (w1 - w) / (w1 - w0);
            t * t * (3.0 - 2.0 * t)
        }
    }

    /// The secondary (null-space) joint velocity q̇₀ at `q` without the
    /// manipulability term (zero for N ≤ 6): q̇_c of step 2.
    fn secondary(&self, q: &[f64; N]) -> [f64; N] {
        let mut out = [0.0; N];
        if N <= 6 {
            return out;
        }
        let kp = self.cfg.posture_gain;
        for ((((o, qi), l), pref), c) in out
            .iter_mut()
            .zip(q.iter())
            .zip(self.chain.limits().iter())
            .zip(self.cfg.preferred_posture.iter())
            .zip(self.secondary.iter())
        {
            // −∂H/∂qᵢ of the Chan–Dubey measure, distances floored.
            let up = (l.position_max - qi).max(c.floor);
            let down = (qi - l.position_min).max(c.floor);
            let ud = up * down;
            let v = c.gain * (c.mid - qi) / (ud * ud) + kp * (pref - qi);
            *o = clamp(v, -c.cap, c.cap);
        }
        out
    }

    /// The band of step 2 (called only for N > 6, w < w₁, k_w > 0): blends
    /// `q0` = q̇_c towards q̇_w = k_w ∇w (from the unshifted factor `gram` of
    /// J Jᵀ), scaled as a whole into the caps, by σ(w). Kept out of line:
    /// the regular regime does not carry its code.
    #[inline(never)]
    fn towards_manipulability(
        &self,
        q0: &mut [f64; N],
        cols: &[[f64; 6]; N],
        gram: &Chol6,
        w: f64,
    ) {
        let sigma = self.activation(w);
        if sigma <= 0.0 {
            return;
        }
        // k_w ∇w scaled as a whole into the caps (its direction kept), then
        // blended in.
        let g = gradient(cols, gram, w);
        let mut scale: f64 = self.cfg.manipulability_gain;
        for (gi, c) in g.iter().zip(self.secondary.iter()) {
            let m = scale * gi.abs();
            if m > c.cap {
                scale *= c.cap / m;
            }
        }
        for (gi, o) in g.iter().zip(q0.iter_mut()) {
            *o = (1.0 - sigma) * *o + sigma * scale * gi;
        }
    }

    /// σ(w) ∈ [0, 1], the weight the manipulability gradient had in the
    /// self-motion of `step` (step 2); 0 where the term was left out
    /// (w ≥ w₁, k_w = 0, N ≤ 6 or [`Conditioning::Singular`]). A function
    /// of the step's w and the settings, so it is not stored in
    /// [`DlsStep`].
    pub fn manipulability_activation(&self, step: &DlsStep<N>) -> f64 {
        if N <= 6
            || self.cfg.manipulability_gain <= 0.0
            || step.conditioning == Conditioning::Singular
        {
            0.0
        } else {
            self.activation(step.manipulability)
        }
    }

    /// The Cholesky factor of `a + λ² I`; when that fails (a numerically
    /// singular `a` with λ² = 0, e.g. after a joint was held), of
    /// `a + λ_max² I`.
    #[inline(always)]
    fn factor(&self, a: &[[f64; 6]; 6], lambda_sq: f64) -> Result<Chol6, ArmError> {
        cholesky6(a, lambda_sq)
            .or_else(|| cholesky6(a, self.cfg.max_damping * self.cfg.max_damping))
            .ok_or(ArmError::Unsolvable)
    }

    /// One step from the commanded joint positions `q` (within the limits)
    /// and the previous commanded joint velocity `qd_prev` towards the
    /// flange twist `twist` = [v; ω] (m/s, rad/s, base coordinates) over
    /// `dt` seconds.
    ///
    /// Errors: a non-finite input (named, with its index), `dt` not finite
    /// and > 0, a `q` outside its limits, a factorisation that fails even
    /// with damping, or a non-finite result; never a non-finite command.
    pub fn step(
        &self,
        q: &[f64; N],
        qd_prev: &[f64; N],
        twist: &[f64; 6],
        dt: f64,
    ) -> Result<DlsStep<N>, ArmError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ArmError::InvalidPeriod);
        }
        check_finite_input("q", q)?;
        check_finite_input("qd_prev", qd_prev)?;
        check_finite_input("twist", twist)?;
        if let Some(joint) = self.chain.outside_limits(q) {
            return Err(ArmError::OutsideLimits { joint });
        }
        // q is checked finite above.
        let frames = self.chain.sweep(q);
        let cols = frames.columns();

        // 1. Damping from the manipulability: w = Π Lᵢᵢ of J Jᵀ = L Lᵀ.
        let a = outer_sum(&cols);
        let w0 = self.cfg.manipulability_threshold;
        let (l, w, conditioning) = match cholesky6(&a, 0.0) {
            Some(l) => {
                let w = l.det_l();
                let cond = if w >= w0 {
                    Conditioning::Regular
                } else {
                    Conditioning::NearSingular
                };
                (Some(l), w, cond)
            }
            None => (None, 0.0, Conditioning::Singular),
        };
        let lambda_sq = if w >= w0 {
            0.0
        } else {
            let ratio = w / w0;
            self.cfg.max_damping * self.cfg.max_damping * (1.0 - ratio * ratio)
        };
        // 2. The secondary motion: q̇_c, and in the band the manipulability
        // gradient from the unshifted factor: the one the solve keeps for
        // w₀ ≤ w < w₁, or, below w₀, the one the damped factor replaces
        // (borrowing it before the match would cost every step a copy).
        let mut q0 = self.secondary(q);
        let band = N > 6 && self.cfg.manipulability_gain > 0.0;
        let mut l = match l {
            Some(l) if lambda_sq == 0.0 => {
                if band && w < self.cfg.manipulability_band {
                    self.towards_manipulability(&mut q0, &cols, &l, w);
                }
                l
            }
            unshifted => {
                if let (true, Some(gram)) = (band, &unshifted) {
                    self.towards_manipulability(&mut q0, &cols, gram, w);
                }
                self.factor(&a, lambda_sq)?
            }
        };

        // The per-joint bounds: position (reach the limit within this step,
        // or stop before it at a_max) and speed. Far from both limits (the
        // common case) the speed limit is the tightest without computing
        // the others.
        let mut lo = [0.0; N];
        let mut hi = [0.0; N];
        let mut bound_lo = [SpeedBound::Velocity; N];
        let mut bound_hi = [SpeedBound::Velocity; N];
        for (((((plo, phi), (blo, bhi)), qi), lim), brake) in lo
            .iter_mut()
            .zip(hi.iter_mut())
            .zip(bound_lo.iter_mut().zip(bound_hi.iter_mut()))
            .zip(q.iter())
            .zip(self.chain.limits().iter())
            .zip(self.braking_distance.iter())
        {
            let v = lim.velocity_max;
            let far = brake.max(v * dt);
            let up = (lim.position_max - qi).max(0.0);
            let down = (qi - lim.position_min).max(0.0);
            let (h, hb) = if up >= far {
                (v, SpeedBound::Velocity)
            } else {
                tightest(v, up / dt, libm::sqrt(2.0 * lim.acceleration_max * up))
            };
            let (m, mb) = if down >= far {
                (v, SpeedBound::Velocity)
            } else {
                tightest(v, down / dt, libm::sqrt(2.0 * lim.acceleration_max * down))
            };
            *phi = h;
            *plo = -m;
            *bhi = hb;
            *blo = mb;
        }

        // Task plus null-space motion; 3. a joint whose position bound
        // the solution crosses is held at that bound and the task solved
        // again with the other joints (at most N rounds).
        let mut held = 0u32;
        let mut qd_held = [0.0; N];
        // J with the held joints' columns zeroed (a copy only once one is).
        let mut cols_w: Option<[[f64; 6]; N]> = None;
        let mut q0w = q0;
        let mut rhs = *twist;
        if N > 6 {
            sub_assign(&mut rhs, &mul_j(&cols, &q0));
        }
        let mut qd_des;
        let mut round = 0;
        loop {
            let y = solve6(&l, &rhs);
            qd_des = mul_jt(cols_w.as_ref().unwrap_or(&cols), &y);
            for ((d, h), z) in qd_des.iter_mut().zip(qd_held.iter()).zip(q0w.iter()) {
                *d += h + z;
            }
            // The joint that crosses a position bound the most.
            let mut worst: Option<(usize, f64, f64)> = None;
            for (i, (((d, lo), hi), (blo, bhi))) in qd_des
                .iter()
                .zip(lo.iter())
                .zip(hi.iter())
                .zip(bound_lo.iter().zip(bound_hi.iter()))
                .enumerate()
            {
                let over = if *d > *hi && *bhi != SpeedBound::Velocity {
                    (d - hi, *hi)
                } else if *d < *lo && *blo != SpeedBound::Velocity {
                    (lo - d, *lo)
                } else {
                    continue;
                };
                if held & bit(i) == 0 && worst.is_none_or(|(_, o, _)| over.0 > o) {
                    worst = Some((i, over.0, over.1));
                }
            }
            let Some((i, _, at)) = worst else { break };
            round += 1;
            if round > N {
                break;
            }
            held |= bit(i);
            if let Some(v) = qd_held.get_mut(i) {
                *v = at;
            }
            if let Some(v) = q0w.get_mut(i) {
                *v = 0.0;
            }
            let cw = cols_w.get_or_insert(cols);
            if let Some(c) = cw.get_mut(i) {
                *c = [0.0; 6];
            }
            rhs = *twist;
            sub_assign(&mut rhs, &mul_j(&cols, &qd_held));
            sub_assign(&mut rhs, &mul_j(cw, &q0w));
            l = self.factor(&outer_sum(cw), lambda_sq)?;
        }

        // 4. The direction-keeping scale s into the box.
        let mut s = 1.0;
        let mut velocity_limited_by = None;
        for (i, ((((lo, hi), d), blo), bhi)) in lo
            .iter()
            .zip(hi.iter())
            .zip(qd_des.iter())
            .zip(bound_lo.iter())
            .zip(bound_hi.iter())
            .enumerate()
        {
            let limit = if *d > *hi {
                Some((hi / d, *bhi))
            } else if *d < *lo {
                Some((lo / d, *blo))
            } else {
                None
            };
            if let Some((si, b)) = limit {
                if si < s {
                    s = si;
                    velocity_limited_by = Some((i, b));
                }
            }
        }

        // 5. Acceleration: scale the change.
        let mut r = 1.0;
        let mut acceleration_limited_by = None;
        for (i, ((d, p), lim)) in qd_des
            .iter()
            .zip(qd_prev.iter())
            .zip(self.chain.limits().iter())
            .enumerate()
        {
            let change = (s * d - p).abs();
            let cap = lim.acceleration_max * dt;
            if change > cap {
                let ri = cap / change;
                if ri < r {
                    r = ri;
                    acceleration_limited_by = Some(i);
                }
            }
        }

        // 6. Hard limits.
        let mut qd = [0.0; N];
        let mut q_next = [0.0; N];
        let mut overridden = 0u32;
        let mut finite = true;
        for (i, (((((out, qn), d), p), (lo, hi)), (qi, lim))) in qd
            .iter_mut()
            .zip(q_next.iter_mut())
            .zip(qd_des.iter())
            .zip(qd_prev.iter())
            .zip(lo.iter().zip(hi.iter()))
            .zip(q.iter().zip(self.chain.limits().iter()))
            .enumerate()
        {
            let v = p + r * (s * d - p);
            let c = clamp(v, *lo, *hi);
            if c != v {
                overridden |= bit(i);
            }
            *out = c;
            *qn = clamp(qi + c * dt, lim.position_min, lim.position_max);
            finite &= c.is_finite() && qn.is_finite();
        }
        if !finite {
            return Err(ArmError::NonFiniteResult);
        }
        let mut e = mul_j(&cols, &qd);
        sub_assign(&mut e, twist);
        let [ex, ey, ez, wx, wy, wz] = e;
        Ok(DlsStep {
            q: q_next,
            qd,
            pose: frames.flange,
            manipulability: w,
            damping: lambda_sq,
            conditioning,
            held,
            velocity_scale: s,
            velocity_limited_by,
            acceleration_scale: r,
            acceleration_limited_by,
            overridden,
            linear_residual: libm::sqrt(ex * ex + ey * ey + ez * ez),
            angular_residual: libm::sqrt(wx * wx + wy * wy + wz * wz),
        })
    }
}

/// J x from the columns.
#[inline]
fn mul_j<const N: usize>(cols: &[[f64; 6]; N], x: &[f64; N]) -> [f64; 6] {
    let mut out = [0.0; 6];
    for (c, xk) in cols.iter().zip(x.iter()) {
        for (o, ck) in out.iter_mut().zip(c.iter()) {
            *o += ck * xk;
        }
    }
    out
}

/// Jᵀ y from the columns.
#[inline]
fn mul_jt<const N: usize>(cols: &[[f64; 6]; N], y: &[f64; 6]) -> [f64; N] {
    let mut out = [0.0; N];
    for (o, c) in out.iter_mut().zip(cols.iter()) {
        *o = c.iter().zip(y.iter()).map(|(a, b)| a * b).sum();
    }
    out
}

#[inline]
fn sub_assign(a: &mut [f64; 6], b: &[f64; 6]) {
    for (x, y) in a.iter_mut().zip(b.iter()) {
        *x -= y;
    }
}

/// Bit `i` of a joint mask (0 past bit 31; [`Chain::new`] allows at most
/// 32 joints).
fn bit(i: usize) -> u32 {
    u32::try_from(i)
        .ok()
        .and_then(|i| 1u32.checked_shl(i))
        .unwrap_or(0)
}

/// The smallest of the three speed bounds and which it is.
fn tightest(velocity: f64, position: f64, braking: f64) -> (f64, SpeedBound) {
    let mut b = (velocity, SpeedBound::Velocity);
    if position < b.0 {
        b = (position, SpeedBound::Position);
    }
    if braking < b.0 {
        b = (braking, SpeedBound::Braking);
    }
    b
}

#[cfg(test)]
mod tests {
    use super::super::arms;
    use super::*;

    fn iiwa() -> Dls<7> {
        Dls::new(arms::iiwa14_r820().unwrap(), arms::IIWA14_DLS).unwrap()
    }

    #[test]
    fn regular_step_follows_the_twist_exactly() {
        let d = iiwa();
        let q = arms::IIWA14_DLS.preferred_posture;
        let twist = [0.05, -0.02, 0.03, 0.0, 0.1, 0.0];
        let r = d.step(&q, &[0.0; 7], &twist, 1e-3).unwrap();
        assert_eq!(r.conditioning, Conditioning::Regular);
        // From rest the acceleration limit binds: the direction is kept.
        assert!(r.acceleration_scale < 1.0);
        let mut prev = r.qd;
        let mut last = r;
        for _ in 0..200 {
            last = d.step(&q, &prev, &twist, 1e-3).unwrap();
            prev = last.qd;
        }
        assert_eq!(last.acceleration_scale, 1.0);
        assert_eq!(last.velocity_scale, 1.0);
        assert!(last.linear_residual < 1e-12 && last.angular_residual < 1e-12);
    }

    #[test]
    fn a_joint_at_its_limit_is_held_and_the_redundant_arm_keeps_the_task() {
        // No null-space motion: the minimum-norm solution would move joint 1.
        let mut cfg = arms::IIWA14_DLS;
        cfg.joint_limit_gain = 0.0;
        cfg.posture_gain = 0.0;
        let d = Dls::new(arms::iiwa14_r820().unwrap(), cfg).unwrap();
        let mut q = arms::IIWA14_DLS.preferred_posture;
        q[0] = d.chain().limits()[0].position_max;
        let (_, j) = d.chain().forward_jacobian(&q).unwrap();
        // The twist joint 1 alone would make, moving up its limit.
        let t: [f64; 6] = core::array::from_fn(|i| 0.05 * j[(i, 0)]);
        let mut prev = [0.0; 7];
        let mut last = None;
        for _ in 0..400 {
            let r = d.step(&q, &prev, &t, 1e-3).unwrap();
            assert!(r.q[0] <= d.chain().limits()[0].position_max);
            prev = r.qd;
            last = Some(r);
        }
        let r = last.unwrap();
        assert_eq!(r.held & 1, 1);
        assert_eq!(r.qd[0], 0.0);
        assert!(
            r.linear_residual < 1e-9 && r.angular_residual < 1e-9,
            "{r:?}"
        );
    }

    #[test]
    fn bad_inputs_are_errors() {
        let d = iiwa();
        let q = arms::IIWA14_DLS.preferred_posture;
        let z = [0.0; 7];
        let t = [0.0; 6];
        assert_eq!(d.step(&q, &z, &t, 0.0), Err(ArmError::InvalidPeriod));
        assert_eq!(d.step(&q, &z, &t, f64::NAN), Err(ArmError::InvalidPeriod));
        let mut bad = t;
        bad[4] = f64::INFINITY;
        assert_eq!(
            d.step(&q, &z, &bad, 1e-3),
            Err(ArmError::NonFinite {
                input: "twist",
                index: 4
            })
        );
        let mut qb = q;
        qb[3] = 3.0;
        assert_eq!(
            d.step(&qb, &z, &t, 1e-3),
            Err(ArmError::OutsideLimits { joint: 3 })
        );
        let mut zb = z;
        zb[6] = f64::NAN;
        assert_eq!(
            d.step(&q, &zb, &t, 1e-3),
            Err(ArmError::NonFinite {
                input: "qd_prev",
                index: 6
            })
        );
    }

    #[test]
    fn rejects_bad_settings() {
        let c = arms::iiwa14_r820().unwrap();
        let mut cfg = arms::IIWA14_DLS;
        cfg.max_damping = 0.0;
        assert_eq!(Dls::new(c, cfg).unwrap_err().field, "dls.max_damping");
        let mut cfg = arms::IIWA14_DLS;
        cfg.preferred_posture[1] = 3.0;
        let e = Dls::new(c, cfg).unwrap_err();
        assert_eq!((e.joint, e.field), (Some(1), "dls.preferred_posture"));
        let mut cfg = arms::IIWA14_DLS;
        cfg.posture_gain = -1.0;
        assert_eq!(Dls::new(c, cfg).unwrap_err().field, "dls.posture_gain");
        let mut cfg = arms::IIWA14_DLS;
        cfg.manipulability_gain = f64::NAN;
        assert_eq!(
            Dls::new(c, cfg).unwrap_err().field,
            "dls.manipulability_gain"
        );
        for band in [0.02, 0.01, f64::INFINITY] {
            let mut cfg = arms::IIWA14_DLS;
            cfg.manipulability_band = band;
            assert_eq!(
                Dls::new(c, cfg).unwrap_err().field,
                "dls.manipulability_band"
            );
        }
    }

    /// The preferred posture with the elbow (joint 4) at `q4`: w is
    /// 0.0101, 0.0326 and 0.1 at q4 = −0.1, −0.3 and −60°.
    fn elbow(q4: f64) -> [f64; 7] {
        let mut q = arms::IIWA14_DLS.preferred_posture;
        q[3] = q4;
        q
    }

    #[test]
    fn the_gradient_term_acts_only_below_w1() {
        let d = iiwa();
        let mut cfg = arms::IIWA14_DLS;
        cfg.manipulability_gain = 0.0;
        let off = Dls::new(arms::iiwa14_r820().unwrap(), cfg).unwrap();
        let t = [0.05, -0.02, 0.03, 0.0, 0.1, 0.0];
        let prev = [0.1, -0.1, 0.05, 0.0, 0.1, 0.0, -0.05];
        // Regular regime, w ≥ w₁: exactly the step without the term.
        let q = arms::IIWA14_DLS.preferred_posture;
        let r = d.step(&q, &prev, &t, 1e-3).unwrap();
        assert!(r.manipulability >= cfg.manipulability_band);
        assert_eq!(d.manipulability_activation(&r), 0.0);
        assert_eq!(r, off.step(&q, &prev, &t, 1e-3).unwrap());
        // In the band: 0 < σ < 1, and the self-motion differs.
        let q = elbow(-0.3);
        let r = d.step(&q, &prev, &t, 1e-3).unwrap();
        assert_eq!(r.conditioning, Conditioning::Regular);
        let w = r.manipulability;
        let tt = (0.04 - w) / (0.04 - 0.02);
        assert!((d.manipulability_activation(&r) - tt * tt * (3.0 - 2.0 * tt)).abs() < 1e-15);
        assert!(d.manipulability_activation(&r) > 0.0 && d.manipulability_activation(&r) < 1.0);
        assert_ne!(r.qd, off.step(&q, &prev, &t, 1e-3).unwrap().qd);
        // Below w₀: fully on; singular: left out.
        let r = d.step(&elbow(-0.1), &prev, &t, 1e-3).unwrap();
        assert_eq!(r.conditioning, Conditioning::NearSingular);
        assert_eq!(d.manipulability_activation(&r), 1.0);
        let r = d.step(&[0.0; 7], &prev, &t, 1e-3).unwrap();
        assert_eq!(r.conditioning, Conditioning::Singular);
        assert_eq!(d.manipulability_activation(&r), 0.0);
    }

    /// With only the gradient in the null space (k_jl = k_p = 0) and a zero
    /// twist, w climbs at every step: to first order
    /// dw/dt = ∇wᵀ (I − J⁺J) q̇₀ ≥ 0, since q̇₀ ∥ ∇w and I − J⁺J is positive
    /// semidefinite even with damping. (Here, with the elbow nearly
    /// stretched, it gets from 0.0101 to 0.0199 in 2 s, levelling off at
    /// w₀, where the damping that lets the flange give way ends.) Without
    /// the term the arm does not move.
    #[test]
    fn the_gradient_alone_raises_w() {
        let mut cfg = arms::IIWA14_DLS;
        cfg.joint_limit_gain = 0.0;
        cfg.posture_gain = 0.0;
        let d = Dls::new(arms::iiwa14_r820().unwrap(), cfg).unwrap();
        cfg.manipulability_gain = 0.0;
        let off = Dls::new(arms::iiwa14_r820().unwrap(), cfg).unwrap();
        let run = |d: &Dls<7>| {
            let (mut q, mut qd) = (elbow(-0.1), [0.0; 7]);
            let mut w = [0.0; 2000];
            for wk in w.iter_mut() {
                let r = d.step(&q, &qd, &[0.0; 6], 1e-3).unwrap();
                *wk = r.manipulability;
                (q, qd) = (r.q, r.qd);
            }
            w
        };
        let w = run(&d);
        assert!(w[0] < cfg.manipulability_threshold);
        assert!(w[1999] > 1.9 * w[0], "{} from {}", w[1999], w[0]);
        for p in w.windows(2) {
            assert!(p[1] >= p[0] - 1e-12, "{} after {}", p[1], p[0]);
        }
        let w = run(&off);
        assert_eq!(w[1999], w[0]);
    }

    #[test]
    fn at_the_stretched_singularity_the_step_is_damped_and_bounded() {
        let d = iiwa();
        let q = [0.0; 7];
        // Straight up: a push along z (the singular direction) at 1 m/s.
        let r = d
            .step(&q, &[0.0; 7], &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], 1e-3)
            .unwrap();
        assert_ne!(r.conditioning, Conditioning::Regular);
        assert!(r.damping > 0.0);
        for (v, l) in r.qd.iter().zip(d.chain().limits()) {
            assert!(v.abs() <= l.velocity_max);
        }
    }
}
