//! Planar geometry for the object model and the contact-change paths:
//! points in the (u, z) plane, polygons, distances (design §11).

/// A point or vector in the plane: `[u, z]` (m). u is horizontal, positive
/// to the robot's right as the robot faces the object; z is up.
pub type Vec2 = [f64; 2];

/// a + b.
pub fn add(a: Vec2, b: Vec2) -> Vec2 {
    [a[0] + b[0], a[1] + b[1]]
}

/// a − b.
pub fn sub(a: Vec2, b: Vec2) -> Vec2 {
    [a[0] - b[0], a[1] - b[1]]
}

/// s·a.
pub fn scale(a: Vec2, s: f64) -> Vec2 {
    [a[0] * s, a[1] * s]
}

/// a · b.
pub fn dot(a: Vec2, b: Vec2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The z component of a × b.
pub fn cross(a: Vec2, b: Vec2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// |a|.
pub fn norm(a: Vec2) -> f64 {
    a[0].hypot(a[1])
}

/// `a` rotated counter-clockwise (as the robot sees the plane) by `angle` rad.
pub fn rotate(a: Vec2, angle: f64) -> Vec2 {
    let (s, c) = angle.sin_cos();
    [c * a[0] - s * a[1], s * a[0] + c * a[1]]
}

/// Twice the signed area of a polygon (> 0: counter-clockwise).
pub fn signed_area2(poly: &[Vec2]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| cross(poly[i], poly[(i + 1) % n]))
        .sum::<f64>()
}

/// The polygon's edges as (start, end) pairs, the last one closing it.
pub fn edges(poly: &[Vec2]) -> impl Iterator<Item = (Vec2, Vec2)> + '_ {
    let n = poly.len();
    (0..n).map(move |i| (poly[i], poly[(i + 1) % n]))
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    let t = if l2 > 0.0 {
        (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    norm(sub(p, add(a, scale(ab, t))))
}

/// Distance from `p` to the polygon's boundary.
pub fn boundary_distance(poly: &[Vec2], p: Vec2) -> f64 {
    edges(poly)
        .map(|(a, b)| point_segment_distance(p, a, b))
        .fold(f64::INFINITY, f64::min)
}

/// True when `p` lies strictly inside the polygon (even-odd rule; points on
/// the boundary may go either way: use [`boundary_distance`] for those).
pub fn inside(poly: &[Vec2], p: Vec2) -> bool {
    let mut c = false;
    for (a, b) in edges(poly) {
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let u = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < u {
                c = !c;
            }
        }
    }
    c
}

/// Signed clearance of `p` from the polygon: the boundary distance, negative
/// inside.
pub fn clearance(poly: &[Vec2], p: Vec2) -> f64 {
    let d = boundary_distance(poly, p);
    if inside(poly, p) {
        -d
    } else {
        d
    }
}

/// True when the closed segments `a`–`b` and `c`–`d` intersect.
pub fn segments_intersect(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool {
    let d1 = cross(sub(b, a), sub(c, a));
    let d2 = cross(sub(b, a), sub(d, a));
    let d3 = cross(sub(d, c), sub(a, c));
    let d4 = cross(sub(d, c), sub(b, c));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |p: Vec2, q: Vec2, r: Vec2, o: f64| {
        o == 0.0
            && r[0] >= p[0].min(q[0])
            && r[0] <= p[0].max(q[0])
            && r[1] >= p[1].min(q[1])
            && r[1] <= p[1].max(q[1])
    };
    on(a, b, c, d1) || on(a, b, d, d2) || on(c, d, a, d3) || on(c, d, b, d4)
}

/// The smallest signed clearance of the segment `a`–`b` from the polygon,
/// sampled every `step` m along it (and at both ends); negative when the
/// segment enters the polygon.
pub fn segment_clearance(poly: &[Vec2], a: Vec2, b: Vec2, step: f64) -> f64 {
    let n = ((norm(sub(b, a)) / step).ceil() as usize).max(1);
    (0..=n)
        .map(|i| clearance(poly, add(a, scale(sub(b, a), i as f64 / n as f64))))
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: [Vec2; 4] = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];

    #[test]
    fn inside_outside_and_clearance() {
        assert!(inside(&SQUARE, [0.5, 0.5]));
        assert!(!inside(&SQUARE, [1.5, 0.5]));
        assert!((clearance(&SQUARE, [0.5, 0.25]) + 0.25).abs() < 1e-12);
        assert!((clearance(&SQUARE, [2.0, 0.5]) - 1.0).abs() < 1e-12);
        assert!(signed_area2(&SQUARE) > 0.0);
    }

    #[test]
    fn segments() {
        assert!(segments_intersect(
            [0.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [1.0, 0.0]
        ));
        assert!(!segments_intersect(
            [0.0, 0.0],
            [1.0, 0.0],
            [0.0, 1.0],
            [1.0, 1.0]
        ));
        // touching at an end
        assert!(segments_intersect(
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0]
        ));
        assert!(segment_clearance(&SQUARE, [-1.0, 0.5], [2.0, 0.5], 0.01) < 0.0);
        let rotated = rotate([1.0, 0.0], core::f64::consts::FRAC_PI_2);
        assert!(rotated[0].abs() < 1e-15 && (rotated[1] - 1.0).abs() < 1e-15);
    }
}
