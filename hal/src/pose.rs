//! Poses and orientations.

/// A unit quaternion `w + xi + yj + zk` (Hamilton convention), rotating
/// vectors from the body frame into the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Quaternion {
    /// Scalar part.
    pub w: f64,
    /// i component.
    pub x: f64,
    /// j component.
    pub y: f64,
    /// k component.
    pub z: f64,
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Quaternion = Quaternion {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::IDENTITY
    }
}

/// A task-space pose: position and a rotation about the world z axis (yaw).
///
/// The gantry the kernel ships with has four task-space axes (x, y, z, yaw);
/// a full orientation is carried as a [`Quaternion`] where it is needed (tool
/// gravity compensation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct Pose {
    /// Position `[x, y, z]` in m.
    pub position: [f64; 3],
    /// Rotation about world z in rad.
    pub yaw: f64,
}

impl Pose {
    /// From a task vector `[x, y, z, yaw]`.
    pub const fn from_task(v: [f64; 4]) -> Self {
        Pose {
            position: [v[0], v[1], v[2]],
            yaw: v[3],
        }
    }
    /// As a task vector `[x, y, z, yaw]`.
    pub const fn to_task(&self) -> [f64; 4] {
        [
            self.position[0],
            self.position[1],
            self.position[2],
            self.yaw,
        ]
    }
}
