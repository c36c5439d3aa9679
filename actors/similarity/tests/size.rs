//! Size enters similarity: a part and its 3× copy are not twins, a 5 % larger copy is.

use engram_events::{Event, ObjectSource};
use engram_similarity::cloud;
use engram_similarity::compare::{Comparer, Method};
use engram_similarity_actor::{nearest, registration, Rank};
use engram_store::{Projection, SemanticMemory};

/// A peg-like cylinder (radius 6 mm, 40 mm long) sampled on its surface, in metres.
fn peg(scale: f32) -> Vec<[f32; 3]> {
    let mut points = Vec::new();
    for i in 0..48 {
        for j in 0..24 {
            let a = i as f32 / 48.0 * std::f32::consts::TAU;
            let z = j as f32 / 23.0 * 0.040;
            points.push([0.006 * a.cos() * scale, 0.006 * a.sin() * scale, z * scale]);
        }
    }
    points
}

/// A flat plate, 60 × 40 × 3 mm, in metres.
fn plate() -> Vec<[f32; 3]> {
    let mut points = Vec::new();
    for i in 0..40 {
        for j in 0..28 {
            let (x, y) = (i as f32 / 39.0 * 0.06, j as f32 / 27.0 * 0.04);
            points.push([x, y, 0.0]);
            points.push([x, y, 0.003]);
        }
    }
    points
}

fn memory(comparer: &Comparer, parts: &[(&str, Vec<[f32; 3]>, bool)]) -> SemanticMemory {
    let mut semantic = SemanticMemory::default();
    let mut seq = 0;
    for (name, raw, sized) in parts {
        let size = sized.then(|| cloud::size(raw)).flatten();
        for e in registration::events(comparer, name, raw, size, ObjectSource::Catalogue).unwrap() {
            semantic.apply(&engram_events::Record {
                seq,
                recorded_at_us: 0,
                origin: None,
                event: e.clone(),
            });
            seq += 1;
            if let Event::ObjectObserved(o) = &e {
                assert_eq!(o.size_m, size);
            }
        }
    }
    semantic
}

#[test]
fn a_part_and_its_three_times_copy_are_not_twins() {
    let model = include_bytes!("../../../models/pointnet.safetensors");
    let comparer = Comparer::from_bytes(Method::PointNet, model, "pointnet").unwrap();
    let parts = [
        ("peg", peg(1.0), true),
        ("peg-xl", peg(1.05), true),
        ("peg-x3", peg(3.0), true),
        ("plate", plate(), true),
    ];
    let semantic = memory(&comparer, &parts);
    let near = |object: &str, among: &[&str]| {
        let among: Vec<String> = among.iter().map(|s| s.to_string()).collect();
        nearest(&comparer, &semantic, object, Some(&among), Rank::Nearest)
            .unwrap()
            .unwrap()
    };
    // Normalised, the three pegs are the same input: shape alone cannot tell them apart.
    let (twin, d_twin) = near("peg", &["peg-xl", "peg-x3"]);
    assert_eq!(twin, "peg-xl");
    let (_, d_x3) = near("peg", &["peg-x3"]);
    assert!(d_twin < 3.0, "5 % larger: {d_twin}");
    assert!(d_x3 > d_twin + 20.0, "3× larger: {d_x3} vs {d_twin}");
    // Size is only a term: a same-size part of another shape is still farther than
    // the 5 % copy.
    let (_, d_plate) = near("peg", &["plate"]);
    assert!(d_plate > d_twin, "plate {d_plate} vs twin {d_twin}");

    // Without a known size (v1 records, files of unknown units) shape alone decides, and
    // the 3× copy is as near as the 5 % one.
    let shape_only = memory(
        &comparer,
        &[("peg", peg(1.0), false), ("peg-x3", peg(3.0), false)],
    );
    let (_, d) = nearest(&comparer, &shape_only, "peg", None, Rank::Nearest)
        .unwrap()
        .unwrap();
    assert!(d < 3.0, "shape only: {d}");
}

#[test]
fn the_size_of_a_cloud_is_its_rms_radius_and_scales_with_it() {
    let s1 = cloud::size(&peg(1.0)).unwrap();
    let s3 = cloud::size(&peg(3.0)).unwrap();
    assert!((s3 / s1 - 3.0).abs() < 1e-4, "{s1} {s3}");
    assert!(s1 > 0.006 && s1 < 0.03, "{s1}");
    assert_eq!(cloud::size(&[]), None);
    assert_eq!(cloud::size(&[[1.0, 1.0, 1.0]; 5]), None);
    assert_eq!(cloud::size(&[[f32::NAN, 0.0, 0.0], [1.0, 0.0, 0.0]]), None);
}
