//! A candidate's trajectory in space: the minimum-jerk plan from the
//! commanded state to the candidate's target, sampled once when the
//! candidate is planned (design §12).
//!
//! The plan is the generator's own piece for a target (a full constraint at
//! rest, [`Quintic::hermite`] per axis, the same duration on every axis),
//! sampled at [`PATH_SEGMENTS`] + 1 instants; the path is the polyline
//! through the samples in x, y, z. From it:
//!
//! - d_h, the distance from a point (the end effector) to the path's
//!   nearest point, and the motion direction there (the segment's unit
//!   vector) — two of the intention network's inputs;
//! - d(i) of eq. 4, the length of the trajectory to the target from there:
//!   d_h plus the arc length left after the nearest point (the way back to
//!   the path, then along it).

use crate::setpoint::Setpoint;
use crate::trajectory::quintic::Quintic;
use crate::trajectory::DofState;
use crate::TaskVector;

/// Segments of a sampled path.
pub const PATH_SEGMENTS: usize = 16;

/// A point or direction in x, y, z.
pub type Point = [f64; 3];

/// The nearest point of a path to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// Distance from the query point to the path, m.
    pub distance: f64,
    /// The unit motion direction of the path there (zero for a path of
    /// zero length).
    pub direction: Point,
    /// Arc length left from the nearest point to the target, m.
    pub remaining: f64,
}

/// A sampled candidate path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandidatePath {
    points: [Point; PATH_SEGMENTS + 1],
    /// Arc length from the start to each sample.
    arc: [f64; PATH_SEGMENTS + 1],
}

fn sub(a: &Point, b: &Point) -> Point {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: &Point, b: &Point) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: &Point) -> f64 {
    libm::sqrt(dot(a, a))
}

impl CandidatePath {
    /// The path of the plan from `from` to `target` (at rest) over
    /// `duration` s (> 0; a non-finite or non-positive duration gives the
    /// straight segment).
    pub fn plan(from: &Setpoint, target: &TaskVector, duration: f64) -> Self {
        let ok = duration.is_finite() && duration > 0.0;
        let mut pieces = [Quintic::default(); 3];
        for (k, q) in pieces.iter_mut().enumerate() {
            let start = DofState {
                position: from.position.get(k).copied().unwrap_or(0.0),
                velocity: if ok {
                    from.velocity.get(k).copied().unwrap_or(0.0)
                } else {
                    0.0
                },
                acceleration: if ok {
                    from.acceleration.get(k).copied().unwrap_or(0.0)
                } else {
                    0.0
                },
            };
            let end = DofState::at(target.get(k).copied().unwrap_or(0.0));
            *q = Quintic::hermite(&start, &end, if ok { duration } else { 1.0 });
        }
        let h = if ok { duration } else { 1.0 };
        let mut points = [[0.0; 3]; PATH_SEGMENTS + 1];
        for (n, p) in points.iter_mut().enumerate() {
            let s = h * n as f64 / PATH_SEGMENTS as f64;
            for (c, q) in p.iter_mut().zip(pieces.iter()) {
                *c = q.state(s).position;
            }
        }
        let mut arc = [0.0; PATH_SEGMENTS + 1];
        let mut total = 0.0;
        for (n, a) in arc.iter_mut().enumerate().skip(1) {
            if let (Some(p), Some(q)) = (points.get(n - 1), points.get(n)) {
                total += norm(&sub(q, p));
            }
            *a = total;
        }
        CandidatePath { points, arc }
    }

    /// The whole path's length, m.
    pub fn length(&self) -> f64 {
        self.arc.last().copied().unwrap_or(0.0)
    }

    /// The samples (start, …, target).
    pub fn points(&self) -> &[Point; PATH_SEGMENTS + 1] {
        &self.points
    }

    /// The nearest point of the path to `p`.
    pub fn nearest(&self, p: &Point) -> Nearest {
        let total = self.length();
        let mut best = Nearest {
            distance: f64::INFINITY,
            direction: [0.0; 3],
            remaining: total,
        };
        let segs = self
            .points
            .windows(2)
            .zip(self.arc.iter().zip(self.arc.iter().skip(1)));
        for (w, (a0, a1)) in segs {
            let (Some(a), Some(b)) = (w.first(), w.get(1)) else {
                continue;
            };
            let ab = sub(b, a);
            let len2 = dot(&ab, &ab);
            let t = if len2 > 0.0 {
                (dot(&sub(p, a), &ab) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]];
            let d = norm(&sub(p, &q));
            if d < best.distance {
                let len = libm::sqrt(len2);
                best = Nearest {
                    distance: d,
                    direction: if len > 0.0 {
                        [ab[0] / len, ab[1] / len, ab[2] / len]
                    } else {
                        best.direction
                    },
                    remaining: total - (a0 + t * (a1 - a0)),
                };
            }
        }
        if !best.distance.is_finite() {
            best.distance = 0.0;
        }
        // A zero-length segment after the nearest one has no direction of its
        // own: take the path's overall one (start → target).
        if best.direction == [0.0; 3] {
            if let (Some(a), Some(b)) = (self.points.first(), self.points.last()) {
                let ab = sub(b, a);
                let len = norm(&ab);
                if len > 0.0 {
                    best.direction = [ab[0] / len, ab[1] / len, ab[2] / len];
                }
            }
        }
        best
    }
}

/// The angle between `force` and the unit `direction`, rad in [0, π]; π/2
/// when either is (numerically) zero — no information.
pub fn angle_between(force: &Point, direction: &Point) -> f64 {
    let (nf, nd) = (norm(force), norm(direction));
    if nf < 1e-9 || nd < 1e-9 {
        return core::f64::consts::FRAC_PI_2;
    }
    let c = (dot(force, direction) / (nf * nd)).clamp(-1.0, 1.0);
    libm::acos(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rest_to_rest_path_is_the_straight_segment() {
        let from = Setpoint::at_rest([0.0, 0.0, 0.0, 0.0]);
        let p = CandidatePath::plan(&from, &[0.3, 0.4, 0.0, 0.0], 1.0);
        assert!((p.length() - 0.5).abs() < 1e-12);
        // Off the path's middle by 0.1 m, perpendicular.
        let n = p.nearest(&[0.15 - 0.08, 0.2 + 0.06, 0.0]);
        assert!((n.distance - 0.1).abs() < 1e-12, "{n:?}");
        assert!((n.remaining - 0.25).abs() < 1e-9, "{n:?}");
        assert!((n.direction[0] - 0.6).abs() < 1e-12 && (n.direction[1] - 0.8).abs() < 1e-12);
        // Beyond the target: the distance to the end, nothing left.
        let n = p.nearest(&[0.6, 0.8, 0.0]);
        assert!((n.distance - 0.5).abs() < 1e-12 && n.remaining.abs() < 1e-12);
    }

    #[test]
    fn a_moving_start_bends_the_path_and_makes_it_longer() {
        let mut from = Setpoint::at_rest([0.0; 4]);
        from.velocity = [0.0, 0.5, 0.0, 0.0];
        let p = CandidatePath::plan(&from, &[0.5, 0.0, 0.0, 0.0], 1.0);
        assert!(p.length() > 0.5 + 1e-3, "{}", p.length());
        // It starts off along +y.
        let n = p.nearest(&[0.0, 0.0, 0.0]);
        assert!(n.direction[1] > 0.5, "{n:?}");
    }

    #[test]
    fn angles() {
        let pi = core::f64::consts::PI;
        assert!((angle_between(&[1.0, 0.0, 0.0], &[1.0, 0.0, 0.0])).abs() < 1e-12);
        assert!((angle_between(&[-2.0, 0.0, 0.0], &[1.0, 0.0, 0.0]) - pi).abs() < 1e-12);
        assert!((angle_between(&[0.0, 3.0, 0.0], &[1.0, 0.0, 0.0]) - pi / 2.0).abs() < 1e-12);
        assert_eq!(angle_between(&[0.0; 3], &[1.0, 0.0, 0.0]), pi / 2.0);
    }
}
