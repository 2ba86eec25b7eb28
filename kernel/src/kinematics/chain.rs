//! The parameter table of a serial arm (design §13): one modified
//! Denavit–Hartenberg row per revolute joint, a fixed flange row, and the
//! joint limits.
//!
//! Row i (joints counted from 1 to N) gives the transform from frame i−1
//! to frame i (Craig's convention):
//!
//! ```text
//! ⁱ⁻¹Tᵢ = Rot_x(α_{i−1}) · Trans_x(a_{i−1}) · Rot_z(θᵢ) · Trans_z(dᵢ),   θᵢ = qᵢ + θ_offset,i
//! ```
//!
//! so joint i turns about the z axis of frame i, and the flange row
//! (`α_N, a_N, d_F, θ_F`, no joint) places the flange frame F in frame N.
//! Frame 0 is the base (world) frame. A [`Chain`] exists only through
//! [`Chain::new`], which checks every number; the accessors and the
//! kinematics on a chain then cannot fail on its parameters.

/// One modified DH row: the fixed part of ⁱ⁻¹Tᵢ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    /// α_{i−1}: twist about x_{i−1}, rad.
    pub alpha: f64,
    /// a_{i−1}: length along x_{i−1}, m.
    pub a: f64,
    /// dᵢ: offset along zᵢ, m.
    pub d: f64,
    /// θ offset added to the joint position (for the flange row: θ_F), rad.
    pub theta_offset: f64,
}

impl DhRow {
    /// A row (α, a, d, θ offset).
    pub const fn new(alpha: f64, a: f64, d: f64, theta_offset: f64) -> Self {
        DhRow {
            alpha,
            a,
            d,
            theta_offset,
        }
    }
}

/// The limits of one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position, rad.
    pub position_min: f64,
    /// Highest position, rad.
    pub position_max: f64,
    /// Largest speed |q̇|, rad/s.
    pub velocity_max: f64,
    /// Largest |q̈|, rad/s².
    pub acceleration_max: f64,
}

impl JointLimits {
    /// Symmetric limits ±`position`, `velocity`, `acceleration`.
    pub const fn symmetric(position: f64, velocity: f64, acceleration: f64) -> Self {
        JointLimits {
            position_min: -position,
            position_max: position,
            velocity_max: velocity,
            acceleration_max: acceleration,
        }
    }
}

/// The table of an N-joint serial arm, as written (unchecked); make a
/// [`Chain`] of it with [`Chain::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainSpec<const N: usize> {
    /// One modified DH row per joint, base to flange.
    pub rows: [DhRow; N],
    /// The fixed row from frame N to the flange frame.
    pub flange: DhRow,
    /// The limits of each joint.
    pub limits: [JointLimits; N],
}

/// Why [`Chain::new`] refused a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChainError {
    /// The joint (0-based) whose row or limits are wrong; `None` for the
    /// flange row or the joint count.
    pub joint: Option<usize>,
    /// The field, e.g. `"limits.velocity_max"` or `"rows.alpha"`.
    pub field: &'static str,
    /// What is wrong with it.
    pub problem: &'static str,
}

impl core::fmt::Display for ChainError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.joint {
            Some(j) => write!(f, "joint {j}: `{}` {}", self.field, self.problem),
            None => write!(f, "`{}` {}", self.field, self.problem),
        }
    }
}

/// Why a serial-arm computation (forward kinematics, Jacobian, a DLS step)
/// refused its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmError {
    /// The input `input` (`"q"`, `"qd_prev"`, `"twist"`) is NaN or infinite
    /// at `index`.
    NonFinite {
        /// Which argument.
        input: &'static str,
        /// Which element.
        index: usize,
    },
    /// The joint position lies outside the joint's limits.
    OutsideLimits {
        /// The joint (0-based).
        joint: usize,
    },
    /// The period Δt is not finite and > 0.
    InvalidPeriod,
    /// J Jᵀ + λ² I could not be factorised even with damping.
    Unsolvable,
    /// The result would not be finite (inputs too large for `f64`).
    NonFiniteResult,
}

impl core::fmt::Display for ArmError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ArmError::NonFinite { input, index } => {
                write!(f, "`{input}[{index}]` is not finite")
            }
            ArmError::OutsideLimits { joint } => {
                write!(f, "joint {joint} is outside its position limits")
            }
            ArmError::InvalidPeriod => f.write_str("the period must be finite and > 0"),
            ArmError::Unsolvable => f.write_str("the damped system could not be factorised"),
            ArmError::NonFiniteResult => f.write_str("the result would not be finite"),
        }
    }
}

/// The most joints a chain may have (the results report joints in a `u32`
/// bit mask).
pub const MAX_JOINTS: usize = 32;

/// A checked N-joint serial arm with its trigonometry of the fixed
/// parameters precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chain<const N: usize> {
    spec: ChainSpec<N>,
    /// (cos α_{i−1}, sin α_{i−1}) per joint.
    pub(crate) twist: [(f64, f64); N],
    /// (cos α_N, sin α_N) and (cos θ_F, sin θ_F) of the flange row.
    pub(crate) flange_trig: ((f64, f64), (f64, f64)),
}

fn check_finite(joint: Option<usize>, field: &'static str, v: f64) -> Result<(), ChainError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ChainError {
            joint,
            field,
            problem: "must be finite",
        })
    }
}

fn check_row(joint: Option<usize>, r: &DhRow) -> Result<(), ChainError> {
    check_finite(joint, "rows.alpha", r.alpha)?;
    check_finite(joint, "rows.a", r.a)?;
    check_finite(joint, "rows.d", r.d)?;
    check_finite(joint, "rows.theta_offset", r.theta_offset)
}

fn cos_sin(x: f64) -> (f64, f64) {
    let (s, c) = libm::sincos(x);
    (c, s)
}

impl<const N: usize> Chain<N> {
    /// Check a table: 1 ≤ N ≤ [`MAX_JOINTS`]; every DH parameter finite;
    /// per joint `position_min < position_max` (both finite),
    /// `velocity_max > 0` and `acceleration_max > 0` (finite).
    pub fn new(spec: ChainSpec<N>) -> Result<Self, ChainError> {
        if N == 0 || N > MAX_JOINTS {
            return Err(ChainError {
                joint: None,
                field: "rows",
                problem: "must have between 1 and 32 joints",
            });
        }
        let mut twist = [(1.0, 0.0); N];
        for (j, ((row, lim), tw)) in spec
            .rows
            .iter()
            .zip(spec.limits.iter())
            .zip(twist.iter_mut())
            .enumerate()
        {
            check_row(Some(j), row)?;
            check_finite(Some(j), "limits.position_min", lim.position_min)?;
            check_finite(Some(j), "limits.position_max", lim.position_max)?;
            if lim.position_min >= lim.position_max {
                return Err(ChainError {
                    joint: Some(j),
                    field: "limits.position_min",
                    problem: "must be below limits.position_max",
                });
            }
            if !(lim.velocity_max.is_finite() && lim.velocity_max > 0.0) {
                return Err(ChainError {
                    joint: Some(j),
                    field: "limits.velocity_max",
                    problem: "must be finite and > 0",
                });
            }
            if !(lim.acceleration_max.is_finite() && lim.acceleration_max > 0.0) {
                return Err(ChainError {
                    joint: Some(j),
                    field: "limits.acceleration_max",
                    problem: "must be finite and > 0",
                });
            }
            *tw = cos_sin(row.alpha);
        }
        check_row(None, &spec.flange).map_err(|e| ChainError {
            field: match e.field {
                "rows.alpha" => "flange.alpha",
                "rows.a" => "flange.a",
                "rows.d" => "flange.d",
                _ => "flange.theta_offset",
            },
            ..e
        })?;
        let flange_trig = (
            cos_sin(spec.flange.alpha),
            cos_sin(spec.flange.theta_offset),
        );
        Ok(Chain {
            spec,
            twist,
            flange_trig,
        })
    }

    /// The checked table.
    pub fn spec(&self) -> &ChainSpec<N> {
        &self.spec
    }

    /// The DH rows.
    pub fn rows(&self) -> &[DhRow; N] {
        &self.spec.rows
    }

    /// The joint limits.
    pub fn limits(&self) -> &[JointLimits; N] {
        &self.spec.limits
    }

    /// The flange row.
    pub fn flange(&self) -> &DhRow {
        &self.spec.flange
    }

    /// The index of the first joint whose `q` lies outside its position
    /// limits, if any (a NaN is outside).
    pub fn outside_limits(&self, q: &[f64; N]) -> Option<usize> {
        q.iter()
            .zip(self.spec.limits.iter())
            .position(|(q, l)| !(*q >= l.position_min && *q <= l.position_max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> ChainSpec<2> {
        ChainSpec {
            rows: [
                DhRow::new(0.0, 0.0, 0.3, 0.0),
                DhRow::new(0.5, 0.2, 0.0, 0.1),
            ],
            flange: DhRow::new(0.0, 0.1, 0.0, 0.0),
            limits: [JointLimits::symmetric(1.0, 1.0, 1.0); 2],
        }
    }

    #[test]
    fn accepts_a_valid_table_and_precomputes_the_twist() {
        let c = Chain::new(spec()).unwrap();
        assert_eq!(c.twist[1], (libm::cos(0.5), libm::sin(0.5)));
        assert_eq!(c.outside_limits(&[0.0, 0.5]), None);
        assert_eq!(c.outside_limits(&[0.0, 1.5]), Some(1));
        assert_eq!(c.outside_limits(&[f64::NAN, 0.0]), Some(0));
    }

    #[test]
    fn names_the_joint_and_field_of_a_bad_value() {
        let mut s = spec();
        s.rows[1].d = f64::NAN;
        let e = Chain::new(s).unwrap_err();
        assert_eq!((e.joint, e.field), (Some(1), "rows.d"));
        let mut s = spec();
        s.limits[0].position_min = 2.0;
        let e = Chain::new(s).unwrap_err();
        assert_eq!((e.joint, e.field), (Some(0), "limits.position_min"));
        let mut s = spec();
        s.limits[1].velocity_max = 0.0;
        assert_eq!(Chain::new(s).unwrap_err().field, "limits.velocity_max");
        let mut s = spec();
        s.limits[1].acceleration_max = f64::INFINITY;
        assert_eq!(Chain::new(s).unwrap_err().field, "limits.acceleration_max");
        let mut s = spec();
        s.flange.a = f64::INFINITY;
        let e = Chain::new(s).unwrap_err();
        assert_eq!((e.joint, e.field), (None, "flange.a"));
        let e = Chain::<0>::new(ChainSpec {
            rows: [],
            flange: DhRow::new(0.0, 0.0, 0.0, 0.0),
            limits: [],
        })
        .unwrap_err();
        assert_eq!(e.field, "rows");
    }
}
