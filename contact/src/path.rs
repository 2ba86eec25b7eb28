//! The path of a hand that changes contact (design §11, seed 002 Fig. 5):
//! off A along its normal, around the object, onto B along B's normal.
//!
//! The knots are: A + c·n_A (lift-off), one or more via points, B + 2c·n_B
//! and B + c·n_B (the approach along B's normal), B. Via points: when the
//! straight segment from the lift-off to B + 2c·n_B keeps `c/2` clear of
//! the outline, one via point at its midpoint pushed away from the COM by
//! c (the curve away from the object); otherwise the vertices of the
//! object's convex hull passed on the shorter way round, each offset
//! outward by `offset` (the hull contains the outline, so a non-convex
//! object's notches are bridged).

use crate::geometry::{self, Vec2};
use crate::object::Object;

/// The most via points a path may have (the generator's plan holds 8
/// constraints: lift-off, vias, two approach knots, the arrival).
pub const MAX_VIAS: usize = 4;

/// The convex hull of `points`, counter-clockwise (Andrew's monotone chain).
pub fn convex_hull(points: &[Vec2]) -> Vec<Vec2> {
    let mut p: Vec<Vec2> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut lower: Vec<Vec2> = Vec::new();
    for &q in &p {
        while lower.len() >= 2
            && geometry::cross(
                geometry::sub(lower[lower.len() - 1], lower[lower.len() - 2]),
                geometry::sub(q, lower[lower.len() - 2]),
            ) <= 0.0
        {
            lower.pop();
        }
        lower.push(q);
    }
    let mut upper: Vec<Vec2> = Vec::new();
    for &q in p.iter().rev() {
        while upper.len() >= 2
            && geometry::cross(
                geometry::sub(upper[upper.len() - 1], upper[upper.len() - 2]),
                geometry::sub(q, upper[upper.len() - 2]),
            ) <= 0.0
        {
            upper.pop();
        }
        upper.push(q);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

/// Position along the closed polygon's boundary (edge index + fraction) of
/// the boundary point nearest to `p`.
fn boundary_param(poly: &[Vec2], p: Vec2) -> f64 {
    let n = poly.len();
    let mut best = (f64::INFINITY, 0.0);
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let ab = geometry::sub(b, a);
        let l2 = geometry::dot(ab, ab);
        let t = if l2 > 0.0 {
            (geometry::dot(geometry::sub(p, a), ab) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = geometry::norm(geometry::sub(p, geometry::add(a, geometry::scale(ab, t))));
        if d < best.0 {
            best = (d, i as f64 + t);
        }
    }
    best.1
}

/// Polyline length.
pub fn length(path: &[Vec2]) -> f64 {
    path.windows(2)
        .map(|w| geometry::norm(geometry::sub(w[1], w[0])))
        .sum()
}

/// The knots of the hand's path from contact `a` to contact `b` of
/// `object`, approach distance `c`, hull offset `offset`: `[lift, vias…,
/// far, near, B]`. `None` when the shorter way round passes more than
/// [`MAX_VIAS`] hull vertices.
pub fn hand_path(object: &Object, a: usize, b: usize, c: f64, offset: f64) -> Option<Vec<Vec2>> {
    let (ka, kb) = (object.contacts[a], object.contacts[b]);
    let lift = geometry::add(ka.point, geometry::scale(ka.normal, c));
    let far = geometry::add(kb.point, geometry::scale(kb.normal, 2.0 * c));
    let near = geometry::add(kb.point, geometry::scale(kb.normal, c));
    let direct = geometry::segment_clearance(&object.outline, lift, far, c / 10.0) >= c / 2.0;
    let mut vias = Vec::new();
    if direct {
        let mid = geometry::scale(geometry::add(lift, far), 0.5);
        let l = geometry::norm(mid);
        let out = if l > 1e-9 {
            geometry::scale(mid, 1.0 / l)
        } else {
            ka.normal
        };
        vias.push(geometry::add(mid, geometry::scale(out, c)));
    } else {
        let hull = convex_hull(&object.outline);
        let n = hull.len();
        let offset_vertex = |i: usize| {
            let prev = hull[(i + n - 1) % n];
            let v = hull[i];
            let next = hull[(i + 1) % n];
            let e1 = geometry::sub(v, prev);
            let e2 = geometry::sub(next, v);
            let n1 = geometry::scale([e1[1], -e1[0]], 1.0 / geometry::norm(e1));
            let n2 = geometry::scale([e2[1], -e2[0]], 1.0 / geometry::norm(e2));
            let s = geometry::add(n1, n2);
            geometry::add(v, geometry::scale(s, 2.0 * offset / geometry::dot(s, s)))
        };
        let pa = boundary_param(&hull, ka.point);
        let pb = boundary_param(&hull, kb.point);
        // hull vertices passed going counter-clockwise from A to B, and
        // clockwise (each in the order passed)
        let nf = n as f64;
        let d = (pb - pa).rem_euclid(nf);
        let mut ccw: Vec<(f64, usize)> = Vec::new();
        let mut cw: Vec<(f64, usize)> = Vec::new();
        for i in 0..n {
            let fwd = (i as f64 - pa).rem_euclid(nf);
            if fwd > 1e-9 && fwd < d - 1e-9 {
                ccw.push((fwd, i));
            } else if fwd > d + 1e-9 {
                cw.push(((pa - i as f64).rem_euclid(nf), i));
            }
        }
        ccw.sort_by(|x, y| x.0.total_cmp(&y.0));
        cw.sort_by(|x, y| x.0.total_cmp(&y.0));
        let ccw: Vec<usize> = ccw.into_iter().map(|x| x.1).collect();
        let cw: Vec<usize> = cw.into_iter().map(|x| x.1).collect();
        let poly = |idx: &[usize]| {
            let mut p = vec![lift];
            p.extend(idx.iter().map(|&i| offset_vertex(i)));
            p.push(far);
            p
        };
        let (pc, pw) = (poly(&ccw), poly(&cw));
        let best = if length(&pc) <= length(&pw) { pc } else { pw };
        vias.extend_from_slice(&best[1..best.len() - 1]);
        if vias.is_empty() {
            // the contacts lie on one hull edge but the segment is not clear
            // (a notch between them): bridge it along the edge, offset
            let mid = geometry::scale(geometry::add(lift, far), 0.5);
            let t = geometry::sub(far, lift);
            let nrm = [t[1], -t[0]];
            let l = geometry::norm(nrm).max(1e-9);
            vias.push(geometry::add(mid, geometry::scale(nrm, offset / l)));
        }
    }
    if vias.len() > MAX_VIAS {
        return None;
    }
    let mut path = vec![lift];
    path.extend(vias);
    path.extend([far, near, kb.point]);
    Some(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_an_l_drops_the_reflex_vertex() {
        let l = [
            [0.0, 0.0],
            [0.6, 0.0],
            [0.6, 0.2],
            [0.2, 0.2],
            [0.2, 0.5],
            [0.0, 0.5],
        ];
        let h = convex_hull(&l);
        assert_eq!(h.len(), 5);
        assert!(!h.contains(&[0.2, 0.2]));
    }

    #[test]
    fn a_box_path_goes_round_the_near_corners() {
        let o = Object::rectangle("b", 0.64, 0.36, 1.0, 0.5, 5, 3);
        // bottom-left (0) to top centre (10): round the left side
        let p = hand_path(&o, 0, 10, 0.05, 0.1).unwrap();
        assert_eq!(p.len(), 6, "{p:?}");
        assert!(p[1][0] < -0.32 && p[2][0] < -0.32, "{p:?}");
        for w in p.windows(2) {
            assert!(geometry::segment_clearance(&o.outline, w[0], w[1], 0.001) > -1e-9);
        }
    }
}
