//! Forces and torques.

use crate::time::Instant;

/// A wrench (force and torque) in a stated frame, newtons and newton-metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Wrench {
    /// Force `[F_x, F_y, F_z]` in N.
    pub force: [f64; 3],
    /// Torque `[τ_x, τ_y, τ_z]` in N·m.
    pub torque: [f64; 3],
}

impl Wrench {
    /// The zero wrench.
    pub const ZERO: Wrench = Wrench {
        force: [0.0; 3],
        torque: [0.0; 3],
    };

    /// From the six components `[F_x, F_y, F_z, τ_x, τ_y, τ_z]`.
    pub const fn from_array(a: [f64; 6]) -> Self {
        Wrench {
            force: [a[0], a[1], a[2]],
            torque: [a[3], a[4], a[5]],
        }
    }

    /// The six components `[F_x, F_y, F_z, τ_x, τ_y, τ_z]`.
    pub const fn to_array(&self) -> [f64; 6] {
        [
            self.force[0],
            self.force[1],
            self.force[2],
            self.torque[0],
            self.torque[1],
            self.torque[2],
        ]
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.force
            .iter()
            .chain(self.torque.iter())
            .all(|v| v.is_finite())
    }
}

/// One reading of the force/torque sensor, in the sensor frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct WrenchSample {
    /// When the sensor took the sample.
    pub stamp: Instant,
    /// The measured wrench (raw: bias and tool weight included).
    pub wrench: Wrench,
    /// The sensor's own saturation or error flag for this sample.
    pub sensor_fault: bool,
}
