//! The object loader never panics: random edits of the shipped box file
//! either load or give an error naming the file.

use proptest::prelude::*;
use tandem_contact::Object;

const BOX: &str = include_str!("../../scenarios/objects/box.toml");

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn edited_object_files_load_or_name_the_problem(
        edits in proptest::collection::vec((0usize..BOX.len(), prop::sample::select(vec![
            "", "-", "0", "1e308", "nan", "[", "]", ",", "=", "\n", "9", ".", "\"",
        ])), 1..4)
    ) {
        let mut text = BOX.to_string();
        for (at, with) in edits {
            let at = at.min(text.len());
            if text.is_char_boundary(at) && text.is_char_boundary((at + 1).min(text.len())) {
                text.replace_range(at..(at + 1).min(text.len()), with);
            }
        }
        match Object::from_toml(&text, "edited.toml") {
            Ok(o) => {
                prop_assert!(o.contacts.len() >= 2 && o.outline.len() >= 3);
                prop_assert!(o.mass > 0.0 && o.friction >= 0.0);
            }
            Err(e) => prop_assert!(e.to_string().starts_with("edited.toml: "), "{}", e),
        }
    }
}

#[test]
fn the_shipped_objects_load() {
    let b = Object::from_toml(BOX, "box.toml").unwrap();
    assert_eq!((b.contacts.len(), b.outline.len()), (16, 4));
    let l = Object::from_toml(
        include_str!("../../scenarios/objects/l-shape.toml"),
        "l.toml",
    )
    .unwrap();
    assert_eq!((l.contacts.len(), l.outline.len()), (16, 6));
    // the L's COM frame: the centroid of the two rectangles at the origin
    let area2: f64 = (0..6)
        .map(|i| {
            let (a, b) = (l.outline[i], l.outline[(i + 1) % 6]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum();
    let cu: f64 = (0..6)
        .map(|i| {
            let (a, b) = (l.outline[i], l.outline[(i + 1) % 6]);
            (a[0] + b[0]) * (a[0] * b[1] - a[1] * b[0])
        })
        .sum::<f64>()
        / (3.0 * area2);
    assert!(cu.abs() < 1e-3, "centroid u {cu}");
}
