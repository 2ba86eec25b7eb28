//! The planar object and its contact points (design §11, seed 002 §IV,
//! Fig. 3), loaded from a TOML file.
//!
//! ```toml
//! name = "box"
//! mass = 9.4                 # kg (> 0)
//! friction = 0.6             # Coulomb coefficient at the hands (≥ 0)
//! com = [0.0, 0.0]           # centre of mass, m, in the outline's frame
//! # the cross-section in the plane of rotation: a simple polygon, m,
//! # [u, z] (u to the robot's right, z up), either winding
//! outline = [[-0.32, -0.18], [0.32, -0.18], [0.32, 0.18], [-0.32, 0.18]]
//!
//! [[contacts]]
//! point = [-0.24, -0.18]     # on the outline (within 1 mm)
//! normal = [0.0, -1.0]       # optional: outward normal; default: the edge's
//! ```
//!
//! Everything is stored in the object frame, whose origin is the COM
//! (Fig. 3): the outline counter-clockwise, the contact normals outward
//! unit vectors.

use crate::geometry::{self, Vec2};
use serde::Deserialize;
use std::fmt;
use std::path::Path;

/// How far (m) a contact point may lie from the outline.
pub const ON_OUTLINE_TOLERANCE: f64 = 1e-3;
/// The heaviest object a file may describe (kg).
pub const MAX_MASS: f64 = 1000.0;
/// The largest friction coefficient a file may give.
pub const MAX_FRICTION: f64 = 10.0;
/// The largest |coordinate| (m) of the outline, the COM and the contacts.
pub const MAX_COORDINATE: f64 = 100.0;

/// A contact point: where a hand may hold the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Position in the object frame (m).
    pub point: Vec2,
    /// Outward unit normal of the surface there, in the object frame.
    pub normal: Vec2,
}

/// A planar object: outline, mass, COM, contact points, friction.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// A name for messages.
    pub name: String,
    /// Mass (kg).
    pub mass: f64,
    /// Coulomb friction coefficient at the hands.
    pub friction: f64,
    /// The outline in the object frame (origin at the COM), counter-clockwise.
    pub outline: Vec<Vec2>,
    /// The contact points, numbered from 0 in file order.
    pub contacts: Vec<Contact>,
}

/// A bad object description: the file, the key and the problem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjectError {
    /// The file (or a label for text that came from elsewhere).
    pub file: String,
    /// The key, e.g. `contacts[3].normal` (empty when the file as a whole
    /// could not be read or parsed).
    pub key: String,
    /// What is wrong.
    pub problem: String,
}

impl fmt::Display for ObjectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}: {}", self.file, self.problem)
        } else {
            write!(f, "{}: {}: {}", self.file, self.key, self.problem)
        }
    }
}

impl std::error::Error for ObjectError {}

/// A number for a message: plain, or in exponent form when huge or tiny.
fn num(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// A point for a message.
fn pt(v: &Vec2) -> String {
    format!("[{}, {}]", num(v[0]), num(v[1]))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    name: Option<String>,
    mass: f64,
    friction: f64,
    com: Vec2,
    outline: Vec<Vec2>,
    contacts: Vec<ContactFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ContactFile {
    point: Vec2,
    normal: Option<Vec2>,
}

impl Object {
    /// Read and check an object file.
    pub fn from_file(path: &Path) -> Result<Object, ObjectError> {
        let label = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ObjectError {
            file: label.clone(),
            key: String::new(),
            problem: format!("cannot read: {e}"),
        })?;
        Object::from_toml(&text, &label)
    }

    /// Parse and check an object description; `file` labels the errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Object, ObjectError> {
        let raw: ObjectFile = toml::from_str(text).map_err(|e| ObjectError {
            file: file.to_string(),
            key: String::new(),
            problem: format!("not a valid object file: {}", e.to_string().trim_end()),
        })?;
        let err = |key: &str, problem: String| ObjectError {
            file: file.to_string(),
            key: key.to_string(),
            problem,
        };
        if !(raw.mass > 0.0 && raw.mass <= MAX_MASS) {
            return Err(err(
                "mass",
                format!("{} must be in (0, {MAX_MASS}] kg", num(raw.mass)),
            ));
        }
        if !(raw.friction >= 0.0 && raw.friction <= MAX_FRICTION) {
            return Err(err(
                "friction",
                format!("{} must be in [0, {MAX_FRICTION}]", num(raw.friction)),
            ));
        }
        let plausible = |v: &Vec2| v.iter().all(|x| x.is_finite() && x.abs() <= MAX_COORDINATE);
        if !plausible(&raw.com) {
            return Err(err(
                "com",
                format!(
                    "{}: each coordinate must be finite and within ±{MAX_COORDINATE} m",
                    pt(&raw.com)
                ),
            ));
        }
        if raw.outline.len() < 3 {
            return Err(err(
                "outline",
                format!("{} vertices: a polygon needs at least 3", raw.outline.len()),
            ));
        }
        for (i, v) in raw.outline.iter().enumerate() {
            if !plausible(v) {
                return Err(err(
                    &format!("outline[{i}]"),
                    format!(
                        "{}: each coordinate must be finite and within ±{MAX_COORDINATE} m",
                        pt(v)
                    ),
                ));
            }
        }
        let mut outline: Vec<Vec2> = raw
            .outline
            .iter()
            .map(|v| geometry::sub(*v, raw.com))
            .collect();
        let n = outline.len();
        for i in 0..n {
            let (a, b) = (outline[i], outline[(i + 1) % n]);
            if geometry::norm(geometry::sub(b, a)) < 1e-9 {
                return Err(err(
                    &format!("outline[{}]", (i + 1) % n),
                    format!("repeats vertex {i}"),
                ));
            }
            for j in i + 1..n {
                // adjacent edges share a vertex; skip those pairs
                if j == i + 1 || (i == 0 && j == n - 1) {
                    continue;
                }
                let (c, d) = (outline[j], outline[(j + 1) % n]);
                if geometry::segments_intersect(a, b, c, d) {
                    return Err(err(
                        "outline",
                        format!(
                            "edges {i}–{} and {j}–{} cross: the outline must be a simple polygon",
                            (i + 1) % n,
                            (j + 1) % n
                        ),
                    ));
                }
            }
        }
        let area2 = geometry::signed_area2(&outline);
        if area2.abs() < 1e-12 {
            return Err(err("outline", "has zero area".into()));
        }
        if area2 < 0.0 {
            outline.reverse();
        }
        if raw.contacts.len() < 2 {
            return Err(err(
                "contacts",
                format!(
                    "{} contact points: two hands need at least 2",
                    raw.contacts.len()
                ),
            ));
        }
        let mut contacts = Vec::with_capacity(raw.contacts.len());
        for (i, c) in raw.contacts.iter().enumerate() {
            let key = format!("contacts[{i}]");
            if !plausible(&c.point) {
                return Err(err(
                    &format!("{key}.point"),
                    format!(
                        "{}: each coordinate must be finite and within ±{MAX_COORDINATE} m",
                        pt(&c.point)
                    ),
                ));
            }
            let p = geometry::sub(c.point, raw.com);
            let (d, edge) = geometry::edges(&outline)
                .enumerate()
                .map(|(k, (a, b))| (geometry::point_segment_distance(p, a, b), k))
                .fold((f64::INFINITY, 0), |m, x| if x.0 < m.0 { x } else { m });
            if d > ON_OUTLINE_TOLERANCE {
                return Err(err(
                    &format!("{key}.point"),
                    format!(
                        "{:?} is {:.4} m from the outline (at most {ON_OUTLINE_TOLERANCE} m)",
                        c.point, d
                    ),
                ));
            }
            let normal = match c.normal {
                Some(nv) => {
                    let l = geometry::norm(nv);
                    if !(l.is_finite() && l > 1e-9) {
                        return Err(err(
                            &format!("{key}.normal"),
                            "must be finite and non-zero".into(),
                        ));
                    }
                    let nv = geometry::scale(nv, 1.0 / l);
                    let probe = geometry::add(p, geometry::scale(nv, 1e-4));
                    if geometry::inside(&outline, probe) {
                        return Err(err(
                            &format!("{key}.normal"),
                            format!(
                                "{:?} points into the object; give the outward normal",
                                c.normal.unwrap_or_default()
                            ),
                        ));
                    }
                    nv
                }
                None => {
                    let a = outline[edge];
                    let b = outline[(edge + 1) % n];
                    let near_vertex = geometry::norm(geometry::sub(p, a))
                        .min(geometry::norm(geometry::sub(p, b)));
                    if near_vertex <= ON_OUTLINE_TOLERANCE {
                        return Err(err(
                            &format!("{key}.normal"),
                            "missing: the point is on a vertex of the outline, where the normal is not defined; give it".into(),
                        ));
                    }
                    let t = geometry::sub(b, a);
                    // counter-clockwise outline: the outward normal is the edge turned clockwise
                    geometry::scale([t[1], -t[0]], 1.0 / geometry::norm(t))
                }
            };
            for (j, o) in contacts.iter().enumerate() {
                let o: &Contact = o;
                if geometry::norm(geometry::sub(o.point, p)) < 1e-6 {
                    return Err(err(
                        &format!("{key}.point"),
                        format!("repeats contacts[{j}]"),
                    ));
                }
            }
            contacts.push(Contact { point: p, normal });
        }
        Ok(Object {
            name: raw.name.unwrap_or_else(|| file.to_string()),
            mass: raw.mass,
            friction: raw.friction,
            outline,
            contacts,
        })
    }

    /// A w × h box (m) with its COM at its centre and `per_long`, `per_short`
    /// evenly spaced contacts on each long and short face (none on a
    /// corner), counter-clockwise from the bottom face.
    pub fn rectangle(
        name: &str,
        w: f64,
        h: f64,
        mass: f64,
        friction: f64,
        per_long: usize,
        per_short: usize,
    ) -> Object {
        let (hw, hh) = (w / 2.0, h / 2.0);
        let outline = vec![[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]];
        let mut contacts = Vec::new();
        let faces: [(Vec2, Vec2, usize, Vec2); 4] = [
            ([-hw, -hh], [hw, -hh], per_long, [0.0, -1.0]),
            ([hw, -hh], [hw, hh], per_short, [1.0, 0.0]),
            ([hw, hh], [-hw, hh], per_long, [0.0, 1.0]),
            ([-hw, hh], [-hw, -hh], per_short, [-1.0, 0.0]),
        ];
        for (a, b, k, normal) in faces {
            for i in 0..k {
                let t = (i as f64 + 1.0) / (k as f64 + 1.0);
                contacts.push(Contact {
                    point: geometry::add(a, geometry::scale(geometry::sub(b, a), t)),
                    normal,
                });
            }
        }
        Object {
            name: name.to_string(),
            mass,
            friction,
            outline,
            contacts,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BOX: &str = r#"
name = "b"
mass = 2.0
friction = 0.5
com = [0.0, 0.1]
outline = [[-0.3, -0.1], [-0.3, 0.3], [0.3, 0.3], [0.3, -0.1]]
[[contacts]]
point = [-0.1, -0.1]
[[contacts]]
point = [0.3, -0.1]
normal = [1.0, -1.0]
"#;

    #[test]
    fn loads_into_the_com_frame_counter_clockwise() {
        let o = Object::from_toml(BOX, "box.toml").unwrap();
        assert!(geometry::signed_area2(&o.outline) > 0.0);
        assert_eq!(o.contacts[0].point, [-0.1, -0.2]);
        assert_eq!(o.contacts[0].normal, [0.0, -1.0]);
        let n = o.contacts[1].normal;
        assert!((n[0] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    }

    fn error(text: &str) -> String {
        Object::from_toml(text, "obj.toml").unwrap_err().to_string()
    }

    #[test]
    fn every_problem_names_file_key_and_problem() {
        let e = error(&BOX.replace("mass = 2.0", "mass = -1.0"));
        assert!(
            e.starts_with("obj.toml: mass: -1 must be in (0, 1000] kg"),
            "{e}"
        );
        let e = error(&BOX.replace("mass = 2.0", "mass = 1e300"));
        assert!(
            e.starts_with("obj.toml: mass: 1e300 must be in (0, 1000] kg"),
            "{e}"
        );
        let e = error(&BOX.replace("com = [0.0, 0.1]", "com = [0.0, 1e9]"));
        assert!(
            e.contains("obj.toml: com: [0, 1e9]: each coordinate must be finite and within ±100 m"),
            "{e}"
        );
        let e = error(&BOX.replace("friction = 0.5", "friction = nan"));
        assert!(e.contains("obj.toml: friction:"), "{e}");
        let e = error(&BOX.replace("point = [-0.1, -0.1]", "point = [-0.1, 0.0]"));
        assert!(
            e.contains("contacts[0].point: [-0.1, 0.0] is 0.1000 m from the outline"),
            "{e}"
        );
        let e = error(&BOX.replace("normal = [1.0, -1.0]", "normal = [-1.0, 1.0]"));
        assert!(
            e.contains("contacts[1].normal: ") && e.contains("points into the object"),
            "{e}"
        );
        let e = error(&BOX.replace("normal = [1.0, -1.0]\n", ""));
        assert!(
            e.contains("contacts[1].normal: missing: the point is on a vertex"),
            "{e}"
        );
        let e = error(&BOX.replace(
            "[[-0.3, -0.1], [-0.3, 0.3], [0.3, 0.3], [0.3, -0.1]]",
            "[[-0.3, -0.1], [0.3, 0.3], [-0.3, 0.3], [0.3, -0.1]]",
        ));
        assert!(
            e.contains("obj.toml: outline: edges") && e.contains("cross"),
            "{e}"
        );
        let e = error(&BOX.replace(
            "[[-0.3, -0.1], [-0.3, 0.3], [0.3, 0.3], [0.3, -0.1]]",
            "[[0.0, 0.0], [1.0, 0.0]]",
        ));
        assert!(e.contains("outline: 2 vertices"), "{e}");
        let e = error(&BOX.replace("mass = 2.0", "mas = 2.0"));
        assert!(
            e.starts_with("obj.toml: not a valid object file:") && e.contains("mas"),
            "{e}"
        );
        let e = error(
            &BOX.replace("point = [0.3, -0.1]", "point = [-0.1, -0.1]")
                .replace("normal = [1.0, -1.0]\n", ""),
        );
        assert!(e.contains("contacts[1].point: repeats contacts[0]"), "{e}");
        let e = Object::from_file(Path::new("no/such/object.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("no/such/object.toml: cannot read"), "{e}");
    }
}
