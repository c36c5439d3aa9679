//! Faithfulness of the simulated cell: physics, camera, pipeline, evaluation.

use engram_rng::Rng;
use engram_sim::camera::{capture, CameraConfig};
use engram_sim::cell::{Cell, CellConfig};
use engram_sim::eval::{evaluate, SimConfig};
use engram_sim::mesh::{parse_obj, parse_stl, MeshError, TriMesh};
use engram_sim::parts;
use engram_sim::pipeline::{GraspParams, ParamError};

fn small() -> SimConfig {
    SimConfig {
        cell: CellConfig {
            parts_count: 10,
            ..CellConfig::default()
        },
        ..SimConfig::default()
    }
}

#[test]
fn parts_settle_inside_the_bin_and_at_rest() {
    for name in ["peg", "washer", "l-bracket", "cup", "bracket-vhacd"] {
        let part = parts::part(name).unwrap();
        let config = CellConfig::default();
        let cell = Cell::heap(part, &config, &mut Rng::new(4));
        assert!(
            cell.parts().len() + 2 >= config.parts_count,
            "{name}: only {} of {} parts stayed in the bin",
            cell.parts().len(),
            config.parts_count
        );
        assert!(cell.at_rest(), "{name}: heap still moving");
        for p in cell.parts() {
            assert!(
                cell.inside_bin(cell.part_position(*p)),
                "{name}: a part outside the bin"
            );
        }
    }
}

#[test]
fn the_catalogue_has_the_paper_kinds_of_pairs() {
    let names: Vec<&str> = parts::catalogue().iter().map(|p| p.name.as_str()).collect();
    assert!(names.len() >= 12, "{names:?}");
    let peg = parts::part("peg").unwrap();
    let xl = parts::part("peg-xl").unwrap();
    let ratio = xl.mesh.area() / peg.mesh.area();
    assert!((ratio - 1.05f32.powi(2)).abs() < 1e-3, "area ratio {ratio}");
    let d = parts::part("bracket").unwrap();
    let d2 = parts::part("bracket-vhacd").unwrap();
    assert_eq!(d.mesh, d2.mesh, "D and D′ share the mesh");
    assert_ne!(d.hulls, d2.hulls, "D′ has its own decomposition");
    assert!(d2.hulls.len() >= 2, "V-HACD should split an L into pieces");
}

#[test]
fn held_out_parts_are_new_names_each_drawn_after_a_catalogue_part_and_differ_in_shape() {
    let catalogue: Vec<&str> = parts::catalogue().iter().map(|p| p.name.as_str()).collect();
    assert!(parts::held_out().len() >= 6);
    for (p, (name, sibling)) in parts::held_out().iter().zip(parts::HELD_OUT_SIBLINGS) {
        assert_eq!(p.name, name);
        assert!(!catalogue.contains(&name), "{name} is in the catalogue");
        let s = parts::part(sibling).expect("the sibling is a catalogue part");
        assert!(catalogue.contains(&sibling));
        assert!(std::ptr::eq(parts::part(name).unwrap(), p), "found by name");
        // Not a copy and not a scaled copy: the surface's RMS radius about its centroid
        // per unit of extent (invariant under scaling) differs.
        let shape = |q: &parts::Part| {
            let (lo, hi) = q.mesh.bounds();
            let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
            let pts = q.mesh.sample_surface(4000, &mut Rng::new(5));
            let c = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).sum::<f32>() / pts.len() as f32);
            let ms = pts
                .iter()
                .map(|p| (0..3).map(|k| (p[k] - c[k]).powi(2)).sum::<f32>())
                .sum::<f32>()
                / pts.len() as f32;
            ms.sqrt() / extent
        };
        let (a, b) = (shape(p), shape(s));
        assert!((a / b - 1.0).abs() > 0.01, "{name} vs {sibling}: {a} {b}");
        assert!(!p.hulls.is_empty() && p.mesh.area() > 0.0);
        // The measure does not tell a scaled copy from its original.
        let (peg, xl) = (parts::part("peg").unwrap(), parts::part("peg-xl").unwrap());
        assert!((shape(xl) / shape(peg) - 1.0).abs() < 0.002);
    }
}

#[test]
fn the_camera_sees_the_heap_from_above() {
    let part = parts::part("box").unwrap();
    let cell = Cell::heap(part, &small().cell, &mut Rng::new(2));
    let config = CameraConfig::default();
    let img = capture(&cell, &config, &mut Rng::new(3));
    assert_eq!((img.width, img.height), (160, 120));
    let (r, c) = (60, 80);
    assert!(img.at(r, c).is_nan() || img.at(r, c) > -0.005);
    let cloud = img.point_cloud(0.005);
    assert!(cloud.len() > 500, "{} points above the floor", cloud.len());
    assert!(cloud.iter().all(|p| p[2] < 0.2));
    let dropped = img.heights.iter().filter(|h| h.is_nan()).count();
    assert!(
        dropped > 0 && dropped < img.heights.len() / 10,
        "{dropped} dropped pixels"
    );
}

/// A parameter set found by `engram optimize` on the peg (see README).
const GOOD_PEG: [f64; 9] = [
    0.005, 0.36, 0.034, 244.16, 55.925, 0.023, 0.006, 0.006, 0.778,
];

#[test]
fn same_seed_same_parameters_same_bits() {
    let part = parts::part("peg").unwrap();
    let params = GraspParams::from_physical(&GOOD_PEG).unwrap();
    let a = evaluate(part, &params, &small(), 4, 11);
    let b = evaluate(part, &params, &small(), 4, 11);
    assert_eq!(a, b);
    assert_eq!(a.score.to_bits(), b.score.to_bits());
    let c = evaluate(part, &params, &small(), 4, 12);
    assert_ne!(a.attempts, c.attempts, "another seed is another heap");
}

#[test]
fn a_sensible_set_grasps_and_a_bad_one_does_not() {
    let part = parts::part("peg").unwrap();
    let good = GraspParams::from_physical(&GOOD_PEG).unwrap();
    let mut shallow = GOOD_PEG;
    shallow[5] = 0.0; // grasp depth 0: the fingers close above the part
    let shallow = GraspParams::from_physical(&shallow).unwrap();
    let (mut good_total, mut bad_total) = (0, 0);
    for seed in 0..2 {
        good_total += evaluate(part, &good, &SimConfig::default(), 10, seed).successes;
        bad_total += evaluate(part, &shallow, &SimConfig::default(), 10, seed).successes;
    }
    assert!(good_total >= 5, "good set: {good_total}/20");
    assert!(bad_total <= 1, "grasp depth 0: {bad_total}/20");
}

#[test]
fn bad_input_is_a_clear_error() {
    let err = GraspParams::from_unit(&[0.5, 0.5, 1.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]).unwrap_err();
    assert_eq!(
        err,
        ParamError::UnitRange {
            name: "top_band",
            value: 1.5
        }
    );
    assert!(GraspParams::from_unit(&[0.5; 8])
        .unwrap_err()
        .to_string()
        .contains("got 8"));
    let err =
        GraspParams::from_physical(&[0.005, 0.36, 0.034, 244.16, 75.0, 0.023, 0.006, 0.006, 0.778])
            .unwrap_err();
    assert!(err.to_string().contains("cone_half_angle = 75"), "{err}");

    let err = parse_obj("v 0 0\nf 1 2 3\n", "bad.obj").unwrap_err();
    assert!(
        err.to_string().contains("line 1: expected 3 numbers"),
        "{err}"
    );
    let err = parse_obj("v 0 0 0\nv 1 0 0\nf 1 2 x\n", "bad.obj").unwrap_err();
    assert!(err.to_string().contains("bad face index"), "{err}");
    assert!(parse_stl(&[0u8; 50], "short.stl")
        .unwrap_err()
        .to_string()
        .contains("shorter than a binary STL header"));
    let mut truncated = vec![0u8; 84];
    truncated[80] = 5; // says 5 triangles, has none
    assert!(parse_stl(&truncated, "t.stl")
        .unwrap_err()
        .to_string()
        .contains("header says 5 triangles"));

    let dir = std::env::temp_dir().join(format!("engram-sim-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let flat = dir.join("flat.obj");
    std::fs::write(&flat, "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n").unwrap();
    assert!(matches!(
        TriMesh::load(&flat, 1.0),
        Err(MeshError::Empty(_))
    ));
    let odd = dir.join("part.step");
    std::fs::write(&odd, "x").unwrap();
    assert!(matches!(
        TriMesh::load(&odd, 1.0),
        Err(MeshError::Format(_))
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn meshes_load_from_obj_and_stl_and_sample_by_area() {
    let obj = "v 0 0 0\nv 0.02 0 0\nv 0 0.02 0\nv 0 0 0.02\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    let a = parse_obj(obj, "tet.obj").unwrap();
    let mut stl = String::from("solid tet\n");
    for t in &a.triangles {
        stl.push_str("facet normal 0 0 0\nouter loop\n");
        for i in t {
            let v = a.vertices[*i as usize];
            stl.push_str(&format!("vertex {} {} {}\n", v[0], v[1], v[2]));
        }
        stl.push_str("endloop\nendfacet\n");
    }
    stl.push_str("endsolid tet\n");
    let b = parse_stl(stl.as_bytes(), "tet.stl").unwrap();
    assert!((a.area() - b.area()).abs() < 1e-9);
    // Area-weighted sampling: the big slanted face (area √3/2 a²) gets its share.
    let cloud = a.sample_surface(20_000, &mut Rng::new(1));
    let on_slant = cloud
        .iter()
        .filter(|p| (p[0] + p[1] + p[2] - 0.02).abs() < 1e-6)
        .count() as f64;
    let share = (3f64.sqrt() / 2.0) / (1.5 + 3f64.sqrt() / 2.0);
    assert!(
        (on_slant / 20_000.0 - share).abs() < 0.02,
        "{}",
        on_slant / 20_000.0
    );
    // A user part gets a V-HACD collision shape.
    let dir = std::env::temp_dir().join(format!("engram-sim-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tet.stl");
    std::fs::write(&path, stl).unwrap();
    let part = parts::load_part("tet", &path, 1.0).unwrap();
    assert!(!part.hulls.is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn near_identical_parts_respond_alike_and_unlike_parts_differ() {
    // Score profiles over a few parameter sets: peg vs peg-xl should agree more than
    // peg vs plate. Fixed seeds: deterministic.
    let mut rng = Rng::new(21);
    let sets: Vec<GraspParams> = (0..6)
        .map(|_| {
            let mut u: Vec<f64> = (0..9).map(|_| rng.uniform()).collect();
            u[5] = 0.3 + 0.5 * u[5];
            GraspParams::from_unit(&u).unwrap()
        })
        .collect();
    let profile = |name: &str| -> Vec<f64> {
        let part = parts::part(name).unwrap();
        sets.iter()
            .map(|p| {
                evaluate(part, p, &small(), 6, 5).score + evaluate(part, p, &small(), 6, 6).score
            })
            .collect()
    };
    let (peg, xl, plate) = (profile("peg"), profile("peg-xl"), profile("plate"));
    let dist = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>();
    assert!(
        dist(&peg, &xl) < dist(&peg, &plate),
        "peg {peg:?} xl {xl:?} plate {plate:?}"
    );
}

#[test]
fn parts_the_cell_cannot_hold_are_refused_by_name() {
    // Regression: an OBJ with coordinates near f32::MAX, or a tetrahedron at
    // `--scale 1e19`, panicked inside parry; a binary STL whose header starts with
    // "solid" was read as ASCII.
    let dir = tempfile::tempdir().unwrap();
    let tet = "v 0 0 0\nv 0.02 0 0\nv 0 0.02 0\nv 0 0 0.02\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    let path = dir.path().join("tet.obj");
    std::fs::write(&path, tet).unwrap();
    assert!(TriMesh::load(&path, 1.0).is_ok());
    for scale in [1e19, 1e-6] {
        let err = TriMesh::load(&path, scale).unwrap_err();
        assert!(matches!(err, MeshError::Size { .. }), "{err}");
        assert!(err.to_string().contains("--scale"), "{err}");
    }
    let huge = dir.path().join("huge.obj");
    std::fs::write(&huge, tet.replace("0.02", "3.4e38")).unwrap();
    assert!(matches!(
        TriMesh::load(&huge, 1.0),
        Err(MeshError::Size { .. })
    ));
    // A small cube far from the origin: f32 would flatten it, parry would panic.
    let far = dir.path().join("far.obj");
    std::fs::write(
        &far,
        tet.replace("v 0 ", "v 2e38 ").replace("v 0.02 ", "v 2e38 "),
    )
    .unwrap();
    assert!(matches!(
        TriMesh::load(&far, 1.0),
        Err(MeshError::Size { .. })
    ));
    // A binary STL with a "solid" header: 80-byte header, count, one 50-byte triangle.
    let mut stl = b"solid but binary, and it says facet in its header".to_vec();
    stl.resize(80, b' ');
    stl.extend_from_slice(&1u32.to_le_bytes());
    for v in [[0.0f32; 3], [0.0; 3], [0.02, 0.0, 0.0], [0.0, 0.02, 0.0]] {
        for c in v {
            stl.extend_from_slice(&c.to_le_bytes());
        }
    }
    stl.extend_from_slice(&[0, 0]);
    let mesh = parse_stl(&stl, "b.stl").unwrap();
    assert_eq!(mesh.triangles.len(), 1);
    assert!((mesh.area() - 0.0002).abs() < 1e-9);
}
