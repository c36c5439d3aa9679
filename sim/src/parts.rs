//! The parts catalogue: procedurally generated industrial-like parts, each a triangle
//! mesh (what the camera and the similarity model see) plus convex pieces (what the
//! physics simulates). Users' parts load from OBJ/STL and are decomposed by V-HACD.

use std::path::Path;
use std::sync::OnceLock;

use rapier3d::parry::transformation::{convex_hull, vhacd::VHACDParameters, vhacd::VHACD};
use rapier3d::prelude::Vector;

use crate::mesh::{MeshError, TriMesh};

/// How a part's collision shape was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Collision {
    /// The convex pieces the part was generated from.
    Pieces,
    /// V-HACD of the part's mesh (as pyBullet users do with CAD models).
    Vhacd,
    /// One convex hull of the whole mesh (concavities filled).
    Hull,
}

/// One part: its mesh and its convex collision pieces, in metres, centred on its
/// bounding box.
#[derive(Debug, Clone)]
pub struct Part {
    /// Catalogue name.
    pub name: String,
    /// What it is.
    pub description: String,
    /// Surface mesh.
    pub mesh: TriMesh,
    /// Convex pieces (vertex sets) of the collision shape.
    pub hulls: Vec<Vec<[f32; 3]>>,
    /// How `hulls` were made.
    pub collision: Collision,
}

type Pieces = Vec<Vec<[f32; 3]>>;

fn cuboid(c: [f32; 3], h: [f32; 3]) -> Vec<[f32; 3]> {
    let mut v = Vec::with_capacity(8);
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                v.push([c[0] + sx * h[0], c[1] + sy * h[1], c[2] + sz * h[2]]);
            }
        }
    }
    v
}

/// An n-gon prism of radius `r` and length `len` along `axis` (0 = x, 1 = y, 2 = z).
fn prism(n: usize, r: f32, len: f32, c: [f32; 3], axis: usize) -> Vec<[f32; 3]> {
    let mut v = Vec::with_capacity(2 * n);
    for end in [-0.5, 0.5] {
        for i in 0..n {
            let a = std::f32::consts::TAU * i as f32 / n as f32;
            let (p, q) = (r * a.cos(), r * a.sin());
            let mut pt = c;
            let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
            pt[axis] += end * len;
            pt[u] += p;
            pt[w] += q;
            v.push(pt);
        }
    }
    v
}

/// A flat ring (about z) as `n` convex trapezoidal segments.
fn ring(n: usize, r_in: f32, r_out: f32, h: f32, z: f32) -> Pieces {
    (0..n)
        .map(|i| {
            let (a0, a1) = (
                std::f32::consts::TAU * i as f32 / n as f32,
                std::f32::consts::TAU * (i + 1) as f32 / n as f32,
            );
            let mut seg = Vec::with_capacity(8);
            for zz in [z - h / 2.0, z + h / 2.0] {
                for (r, a) in [(r_in, a0), (r_out, a0), (r_in, a1), (r_out, a1)] {
                    seg.push([r * a.cos(), r * a.sin(), zz]);
                }
            }
            seg
        })
        .collect()
}

/// A capsule along x: a convex point set on two hemispheres.
fn capsule(r: f32, half_len: f32) -> Vec<[f32; 3]> {
    let mut v = Vec::new();
    for i in 0..=6 {
        let polar = std::f32::consts::FRAC_PI_2 * i as f32 / 6.0;
        for j in 0..12 {
            let az = std::f32::consts::TAU * j as f32 / 12.0;
            let (s, c) = (polar.sin(), polar.cos());
            for side in [-1.0, 1.0] {
                v.push([
                    side * (half_len + r * c),
                    r * s * az.cos(),
                    r * s * az.sin(),
                ]);
            }
        }
    }
    v
}

fn scaled(pieces: Pieces, k: f32) -> Pieces {
    pieces
        .into_iter()
        .map(|p| p.into_iter().map(|v| v.map(|c| c * k)).collect())
        .collect()
}

fn hull_mesh(points: &[[f32; 3]]) -> TriMesh {
    let pts: Vec<Vector> = points
        .iter()
        .map(|p| Vector::new(p[0], p[1], p[2]))
        .collect();
    let (vertices, triangles) = convex_hull(&pts);
    TriMesh {
        vertices: vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
        triangles,
    }
}

fn centre(pieces: &mut Pieces) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for v in pieces.iter().flatten() {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    for v in pieces.iter_mut().flatten() {
        for k in 0..3 {
            v[k] -= c[k];
        }
    }
}

fn from_pieces(name: &str, description: &str, mut pieces: Pieces) -> Part {
    centre(&mut pieces);
    let mut mesh = TriMesh::default();
    for p in &pieces {
        mesh.extend(&hull_mesh(p));
    }
    Part {
        name: name.into(),
        description: description.into(),
        mesh,
        hulls: pieces,
        collision: Collision::Pieces,
    }
}

/// V-HACD pieces of a mesh (computed once per part; tens to hundreds of ms).
pub fn vhacd_hulls(mesh: &TriMesh) -> Pieces {
    let points: Vec<Vector> = mesh
        .vertices
        .iter()
        .map(|v| Vector::new(v[0], v[1], v[2]))
        .collect();
    let params = VHACDParameters {
        resolution: 48,
        max_convex_hulls: 16,
        ..VHACDParameters::default()
    };
    let decomposition = VHACD::decompose(&params, &points, &mesh.triangles, true);
    decomposition
        .compute_exact_convex_hulls(&points, &mesh.triangles)
        .into_iter()
        .map(|(verts, _)| verts.iter().map(|v| [v.x, v.y, v.z]).collect::<Vec<_>>())
        .filter(|h| h.len() >= 4)
        .collect()
}

fn generated() -> Vec<Part> {
    let peg = || vec![prism(16, 0.012, 0.06, [0.0; 3], 0)];
    let tee = || {
        vec![
            prism(12, 0.009, 0.07, [0.0; 3], 0),
            prism(12, 0.009, 0.035, [0.0, 0.0175, 0.0], 1),
        ]
    };
    let bracket = || {
        vec![
            cuboid([0.0, 0.0, 0.0], [0.025, 0.012, 0.0025]),
            cuboid([-0.0225, 0.0, 0.0175], [0.0025, 0.012, 0.0175]),
        ]
    };
    let mut parts = vec![
        from_pieces("peg", "cylindrical peg, 24 mm × 60 mm", peg()),
        from_pieces(
            "peg-xl",
            "the same peg, 5 % larger (near-identical pair with peg)",
            scaled(peg(), 1.05),
        ),
        from_pieces(
            "hex-nut",
            "M12-like hex nut, 40 mm across, 12 mm thick",
            ring(6, 0.01, 0.02, 0.012, 0.0),
        ),
        from_pieces(
            "washer",
            "flat washer, 44 mm outer, 22 mm inner, 4 mm",
            ring(8, 0.011, 0.022, 0.004, 0.0),
        ),
        from_pieces(
            "l-bracket",
            "L-shaped bracket, 50 × 24 × 40 mm, 5 mm sheet",
            bracket(),
        ),
        from_pieces(
            "t-pipe",
            "T-shaped pipe fitting, 70 mm run, 18 mm bore",
            tee(),
        ),
        from_pieces(
            "plate",
            "flat plate, 60 × 40 × 5 mm",
            vec![cuboid([0.0; 3], [0.03, 0.02, 0.0025])],
        ),
        from_pieces(
            "cross",
            "cross-shaped spacer, 60 mm arms, 10 mm thick",
            vec![
                cuboid([0.0; 3], [0.03, 0.0075, 0.005]),
                cuboid([0.0; 3], [0.0075, 0.03, 0.005]),
            ],
        ),
        from_pieces(
            "capsule-rod",
            "rounded rod, 16 mm × 70 mm",
            vec![capsule(0.008, 0.027)],
        ),
        from_pieces("gear", "spur gear, 40 mm, 10 teeth, 8 mm thick", {
            let mut g = vec![prism(16, 0.017, 0.008, [0.0; 3], 2)];
            for i in 0..10 {
                let a = std::f32::consts::TAU * i as f32 / 10.0;
                let (c, s) = (a.cos(), a.sin());
                let tooth: Vec<[f32; 3]> = cuboid([0.0; 3], [0.004, 0.0025, 0.004])
                    .into_iter()
                    .map(|p| {
                        let x = p[0] + 0.018;
                        [x * c - p[1] * s, x * s + p[1] * c, p[2]]
                    })
                    .collect();
                g.push(tooth);
            }
            g
        }),
        from_pieces(
            "clip",
            "U-shaped clip, 40 × 30 × 10 mm",
            vec![
                cuboid([0.0, 0.0, 0.0], [0.02, 0.005, 0.005]),
                cuboid([-0.015, 0.015, 0.0], [0.005, 0.015, 0.005]),
                cuboid([0.015, 0.015, 0.0], [0.005, 0.015, 0.005]),
            ],
        ),
        from_pieces("cup", "open cup, 36 mm diameter, 32 mm tall", {
            let mut c = vec![prism(16, 0.018, 0.004, [0.0, 0.0, -0.014], 2)];
            c.extend(ring(6, 0.015, 0.018, 0.028, 0.002));
            c
        }),
        from_pieces("box", "cube, 30 mm", vec![cuboid([0.0; 3], [0.015; 3])]),
        from_pieces(
            "bracket",
            "deep L bracket as generated (pair with bracket-vhacd)",
            {
                vec![
                    cuboid([0.0, 0.0, 0.0], [0.03, 0.015, 0.003]),
                    cuboid([-0.027, 0.0, 0.02], [0.003, 0.015, 0.02]),
                ]
            },
        ),
    ];
    // The paper's D/D′: the same part, its collision shape from V-HACD of its mesh.
    let mut d = parts[parts.len() - 1].clone();
    d.name = "bracket-vhacd".into();
    d.description = "bracket with its collision shape from V-HACD of the mesh (D′ of D)".into();
    d.hulls = vhacd_hulls(&d.mesh);
    d.collision = Collision::Vhacd;
    parts.push(d);
    parts
}

/// The built-in parts (built, decomposed and cached on first use).
pub fn catalogue() -> &'static [Part] {
    static CATALOGUE: OnceLock<Vec<Part>> = OnceLock::new();
    CATALOGUE.get_or_init(generated)
}

/// A built-in part by name: the catalogue's or a held-out one.
pub fn part(name: &str) -> Option<&'static Part> {
    catalogue()
        .iter()
        .chain(held_out())
        .find(|p| p.name == name)
}

/// Held-out parts, each paired with the catalogue part it was drawn after
/// ([`HELD_OUT_SIBLINGS`]) and differing from it in shape — not only in scale or
/// collision model, as the paper's pairs do. No model is trained on them (training
/// draws on [`catalogue`]), so retrieval measured on them is retrieval of parts never
/// seen; the robot can learn them as new arrivals (`engram life --parts square-nut`).
pub fn held_out() -> &'static [Part] {
    static HELD_OUT: OnceLock<Vec<Part>> = OnceLock::new();
    HELD_OUT.get_or_init(generated_held_out)
}

/// Each held-out part and the catalogue part it was drawn after.
pub const HELD_OUT_SIBLINGS: [(&str, &str); 8] = [
    ("square-nut", "hex-nut"),
    ("hex-bar", "peg"),
    ("flanged-peg", "peg"),
    ("t-bracket", "bracket"),
    ("z-bracket", "l-bracket"),
    ("bushing", "washer"),
    ("flat-bar", "plate"),
    ("long-clip", "clip"),
];

fn generated_held_out() -> Vec<Part> {
    vec![
        from_pieces(
            "square-nut",
            "square nut, 40 mm across, 12 mm thick (the hex-nut with 4 sides)",
            ring(4, 0.01, 0.02, 0.012, 0.0),
        ),
        from_pieces(
            "hex-bar",
            "hexagonal bar, 24 mm × 60 mm (the peg with 6 faces)",
            vec![prism(6, 0.012, 0.06, [0.0; 3], 0)],
        ),
        from_pieces(
            "flanged-peg",
            "peg, 24 mm × 54 mm, with a 40 mm flange 6 mm thick at one end",
            vec![
                prism(16, 0.012, 0.054, [0.003, 0.0, 0.0], 0),
                prism(16, 0.02, 0.006, [-0.027, 0.0, 0.0], 0),
            ],
        ),
        from_pieces(
            "t-bracket",
            "inverted-T bracket, 60 × 30 × 43 mm, 6 mm sheet (the bracket's web moved to the middle)",
            vec![
                cuboid([0.0, 0.0, 0.0], [0.03, 0.015, 0.003]),
                cuboid([0.0, 0.0, 0.02], [0.003, 0.015, 0.02]),
            ],
        ),
        from_pieces(
            "z-bracket",
            "Z bracket, 50 × 24 × 40 mm, 5 mm sheet (the l-bracket with a top flange)",
            vec![
                cuboid([0.0, 0.0, 0.0], [0.025, 0.012, 0.0025]),
                cuboid([-0.0225, 0.0, 0.0175], [0.0025, 0.012, 0.0175]),
                cuboid([-0.045, 0.0, 0.035], [0.02, 0.012, 0.0025]),
            ],
        ),
        from_pieces(
            "bushing",
            "bushing, 32 mm outer, 16 mm inner, 20 mm long (a thick washer)",
            ring(8, 0.008, 0.016, 0.02, 0.0),
        ),
        from_pieces(
            "flat-bar",
            "flat bar, 70 × 16 × 6 mm (a narrow plate)",
            vec![cuboid([0.0; 3], [0.035, 0.008, 0.003])],
        ),
        from_pieces(
            "long-clip",
            "U-shaped clip with 50 mm legs, 40 × 50 × 10 mm",
            vec![
                cuboid([0.0, 0.0, 0.0], [0.02, 0.005, 0.005]),
                cuboid([-0.015, 0.025, 0.0], [0.005, 0.025, 0.005]),
                cuboid([0.015, 0.025, 0.0], [0.005, 0.025, 0.005]),
            ],
        ),
    ]
}

/// A user's part from an OBJ or STL file (coordinates × `scale`), centred, with a
/// V-HACD collision shape.
pub fn load_part(name: &str, path: &Path, scale: f32) -> Result<Part, MeshError> {
    let mut mesh = TriMesh::load(path, scale)?;
    let (lo, hi) = mesh.bounds();
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    for v in &mut mesh.vertices {
        for k in 0..3 {
            v[k] -= c[k];
        }
    }
    let hulls = vhacd_hulls(&mesh);
    if hulls.is_empty() {
        return Err(MeshError::Empty(path.display().to_string()));
    }
    Ok(Part {
        name: name.into(),
        description: format!("loaded from {}", path.display()),
        mesh,
        hulls,
        collision: Collision::Vhacd,
    })
}
