//! A procedural dataset of part-like shapes (no ModelNet40 offline): ≥ 20 classes, each a
//! family of surfaces with random dimensions and proportions, sampled by area.

use engram_rng::Rng;

type P = [f32; 3];

/// One surface patch kind, in its local frame.
#[derive(Debug, Clone, Copy)]
enum Patch {
    /// Box surface with half-extents.
    Box([f32; 3]),
    /// Cylinder side (axis z), radius, half-height, with or without caps.
    Cylinder { r: f32, h: f32, caps: bool },
    /// Sphere of radius r (z ≥ zmin·r only, for bowls).
    Sphere { r: f32, zmin: f32 },
    /// Torus about z.
    Torus { big: f32, small: f32 },
    /// Cone side (apex up) with base radius and height, plus base disc.
    Cone { r: f32, h: f32 },
    /// Annulus in the z = 0 plane.
    Annulus { r_in: f32, r_out: f32 },
}

impl Patch {
    fn area(&self) -> f32 {
        let pi = std::f32::consts::PI;
        match *self {
            Patch::Box([a, b, c]) => 8.0 * (a * b + b * c + a * c),
            Patch::Cylinder { r, h, caps } => {
                2.0 * pi * r * 2.0 * h + if caps { 2.0 * pi * r * r } else { 0.0 }
            }
            Patch::Sphere { r, zmin } => 2.0 * pi * r * r * (1.0 - zmin),
            Patch::Torus { big, small } => 4.0 * pi * pi * big * small,
            Patch::Cone { r, h } => pi * r * (r * r + h * h).sqrt() + pi * r * r,
            Patch::Annulus { r_in, r_out } => pi * (r_out * r_out - r_in * r_in),
        }
    }

    fn sample(&self, rng: &mut Rng) -> P {
        let u = |rng: &mut Rng| rng.uniform() as f32;
        let tau = std::f32::consts::TAU;
        match *self {
            Patch::Box([a, b, c]) => {
                let faces = [b * c, a * c, a * b];
                let t = u(rng) * (faces[0] + faces[1] + faces[2]);
                let axis = if t < faces[0] {
                    0
                } else if t < faces[0] + faces[1] {
                    1
                } else {
                    2
                };
                let half = [a, b, c];
                let mut p = [0.0; 3];
                for k in 0..3 {
                    p[k] = (2.0 * u(rng) - 1.0) * half[k];
                }
                p[axis] = if u(rng) < 0.5 {
                    -half[axis]
                } else {
                    half[axis]
                };
                p
            }
            Patch::Cylinder { r, h, caps } => {
                let side = 2.0 * r * 2.0 * h;
                let cap = if caps { r * r } else { 0.0 };
                let a = tau * u(rng);
                if u(rng) * (side + 2.0 * cap) < side {
                    [r * a.cos(), r * a.sin(), (2.0 * u(rng) - 1.0) * h]
                } else {
                    let rr = r * u(rng).sqrt();
                    [
                        rr * a.cos(),
                        rr * a.sin(),
                        if u(rng) < 0.5 { -h } else { h },
                    ]
                }
            }
            Patch::Sphere { r, zmin } => {
                let z = zmin + (1.0 - zmin) * u(rng);
                let z = 2.0 * z - 1.0;
                let z = z.max(zmin);
                let a = tau * u(rng);
                let s = (1.0 - z * z).max(0.0).sqrt();
                [r * s * a.cos(), r * s * a.sin(), r * z]
            }
            Patch::Torus { big, small } => loop {
                let (a, b) = (tau * u(rng), tau * u(rng));
                // Rejection for area uniformity: weight (big + small cos b) / (big + small).
                if u(rng) * (big + small) <= big + small * b.cos() {
                    let rr = big + small * b.cos();
                    break [rr * a.cos(), rr * a.sin(), small * b.sin()];
                }
            },
            Patch::Cone { r, h } => {
                let side = r * (r * r + h * h).sqrt();
                let a = tau * u(rng);
                if u(rng) * (side + r * r) < side {
                    let t = u(rng).sqrt();
                    [r * t * a.cos(), r * t * a.sin(), h * (1.0 - t)]
                } else {
                    let rr = r * u(rng).sqrt();
                    [rr * a.cos(), rr * a.sin(), 0.0]
                }
            }
            Patch::Annulus { r_in, r_out } => {
                let rr = (r_in * r_in + u(rng) * (r_out * r_out - r_in * r_in)).sqrt();
                let a = tau * u(rng);
                [rr * a.cos(), rr * a.sin(), 0.0]
            }
        }
    }
}

/// A patch placed by a rotation (about x, y, then z, radians) and a translation.
#[derive(Debug, Clone, Copy)]
struct Placed {
    patch: Patch,
    rot: [f32; 3],
    at: [f32; 3],
}

fn rotate(p: P, r: [f32; 3]) -> P {
    let (sx, cx) = r[0].sin_cos();
    let (sy, cy) = r[1].sin_cos();
    let (sz, cz) = r[2].sin_cos();
    let p = [p[0], cx * p[1] - sx * p[2], sx * p[1] + cx * p[2]];
    let p = [cy * p[0] + sy * p[2], p[1], -sy * p[0] + cy * p[2]];
    [cz * p[0] - sz * p[1], sz * p[0] + cz * p[1], p[2]]
}

fn sample_shape(parts: &[Placed], n: usize, rng: &mut Rng) -> Vec<P> {
    let areas: Vec<f32> = parts.iter().map(|p| p.patch.area()).collect();
    let total: f32 = areas.iter().sum();
    (0..n)
        .map(|_| {
            let mut t = rng.uniform() as f32 * total;
            let mut i = 0;
            while i + 1 < parts.len() && t > areas[i] {
                t -= areas[i];
                i += 1;
            }
            let pl = parts[i];
            let p = rotate(pl.patch.sample(rng), pl.rot);
            [p[0] + pl.at[0], p[1] + pl.at[1], p[2] + pl.at[2]]
        })
        .collect()
}

/// Names of the procedural classes, in label order.
pub const CLASSES: [&str; 22] = [
    "box",
    "plate",
    "bar",
    "cylinder",
    "disc",
    "rod",
    "tube",
    "sphere",
    "bowl",
    "cone",
    "torus",
    "washer",
    "capsule",
    "l-shape",
    "t-shape",
    "cross",
    "u-shape",
    "hex-prism",
    "cup",
    "gear",
    "dumbbell",
    "wedge",
];

const HALF_PI: f32 = std::f32::consts::FRAC_PI_2;

fn placed(patch: Patch) -> Placed {
    Placed {
        patch,
        rot: [0.0; 3],
        at: [0.0; 3],
    }
}

/// One random instance of class `label` with `n` surface points (not normalised).
pub fn instance(label: usize, n: usize, rng: &mut Rng) -> Vec<P> {
    let mut v = |lo: f32, hi: f32| lo + (hi - lo) * rng.uniform() as f32;
    let shape: Vec<Placed> = match CLASSES[label % CLASSES.len()] {
        "box" => vec![placed(Patch::Box([v(0.8, 1.2), v(0.8, 1.2), v(0.8, 1.2)]))],
        "plate" => vec![placed(Patch::Box([
            v(1.0, 1.5),
            v(0.6, 1.0),
            v(0.05, 0.12),
        ]))],
        "bar" => vec![placed(Patch::Box([
            v(1.5, 2.5),
            v(0.2, 0.35),
            v(0.2, 0.35),
        ]))],
        "cylinder" => vec![placed(Patch::Cylinder {
            r: v(0.7, 1.0),
            h: v(0.7, 1.1),
            caps: true,
        })],
        "disc" => vec![placed(Patch::Cylinder {
            r: v(1.0, 1.3),
            h: v(0.08, 0.18),
            caps: true,
        })],
        "rod" => vec![placed(Patch::Cylinder {
            r: v(0.15, 0.3),
            h: v(1.5, 2.2),
            caps: true,
        })],
        "tube" => {
            let (r, h) = (v(0.6, 0.9), v(0.8, 1.4));
            vec![
                placed(Patch::Cylinder { r, h, caps: false }),
                placed(Patch::Cylinder {
                    r: r * v(0.6, 0.8),
                    h,
                    caps: false,
                }),
            ]
        }
        "sphere" => vec![placed(Patch::Sphere {
            r: v(0.8, 1.2),
            zmin: -1.0,
        })],
        "bowl" => vec![Placed {
            patch: Patch::Sphere {
                r: v(0.8, 1.2),
                zmin: v(-0.1, 0.3),
            },
            rot: [std::f32::consts::PI, 0.0, 0.0],
            at: [0.0; 3],
        }],
        "cone" => vec![placed(Patch::Cone {
            r: v(0.7, 1.1),
            h: v(1.2, 2.0),
        })],
        "torus" => vec![placed(Patch::Torus {
            big: v(0.9, 1.2),
            small: v(0.25, 0.45),
        })],
        "washer" => {
            let (ri, ro, h) = (v(0.4, 0.6), v(1.0, 1.3), v(0.05, 0.1));
            vec![
                Placed {
                    patch: Patch::Annulus {
                        r_in: ri,
                        r_out: ro,
                    },
                    rot: [0.0; 3],
                    at: [0.0, 0.0, h],
                },
                Placed {
                    patch: Patch::Annulus {
                        r_in: ri,
                        r_out: ro,
                    },
                    rot: [0.0; 3],
                    at: [0.0, 0.0, -h],
                },
                placed(Patch::Cylinder {
                    r: ro,
                    h,
                    caps: false,
                }),
                placed(Patch::Cylinder {
                    r: ri,
                    h,
                    caps: false,
                }),
            ]
        }
        "capsule" => {
            let (r, h) = (v(0.25, 0.4), v(0.8, 1.4));
            vec![
                placed(Patch::Cylinder { r, h, caps: false }),
                Placed {
                    patch: Patch::Sphere { r, zmin: 0.0 },
                    rot: [0.0; 3],
                    at: [0.0, 0.0, h],
                },
                Placed {
                    patch: Patch::Sphere { r, zmin: 0.0 },
                    rot: [std::f32::consts::PI, 0.0, 0.0],
                    at: [0.0, 0.0, -h],
                },
            ]
        }
        "l-shape" => {
            let (a, t, w) = (v(0.8, 1.2), v(0.08, 0.15), v(0.3, 0.6));
            let b = v(0.5, 1.0);
            vec![
                Placed {
                    patch: Patch::Box([a, w, t]),
                    rot: [0.0; 3],
                    at: [0.0, 0.0, 0.0],
                },
                Placed {
                    patch: Patch::Box([t, w, b]),
                    rot: [0.0; 3],
                    at: [-a + t, 0.0, b - t],
                },
            ]
        }
        "t-shape" => {
            let (a, r) = (v(1.0, 1.4), v(0.2, 0.35));
            let b = v(0.5, 0.9);
            vec![
                Placed {
                    patch: Patch::Cylinder {
                        r,
                        h: a,
                        caps: true,
                    },
                    rot: [0.0, HALF_PI, 0.0],
                    at: [0.0; 3],
                },
                Placed {
                    patch: Patch::Cylinder {
                        r,
                        h: b / 2.0,
                        caps: true,
                    },
                    rot: [HALF_PI, 0.0, 0.0],
                    at: [0.0, b / 2.0, 0.0],
                },
            ]
        }
        "cross" => {
            let (a, w, t) = (v(1.0, 1.3), v(0.2, 0.35), v(0.1, 0.25));
            vec![placed(Patch::Box([a, w, t])), placed(Patch::Box([w, a, t]))]
        }
        "u-shape" => {
            let (a, w, t, b) = (v(0.8, 1.1), v(0.2, 0.4), v(0.12, 0.2), v(0.6, 1.0));
            vec![
                placed(Patch::Box([a, t, w])),
                Placed {
                    patch: Patch::Box([t, b, w]),
                    rot: [0.0; 3],
                    at: [a - t, b, 0.0],
                },
                Placed {
                    patch: Patch::Box([t, b, w]),
                    rot: [0.0; 3],
                    at: [-a + t, b, 0.0],
                },
            ]
        }
        "hex-prism" => {
            let (r, h) = (v(0.8, 1.1), v(0.3, 0.8));
            (0..6)
                .map(|i| {
                    let a = std::f32::consts::TAU * i as f32 / 6.0;
                    let d = r * (std::f32::consts::PI / 6.0).cos();
                    Placed {
                        patch: Patch::Box([0.0, r / 2.0, h]),
                        rot: [0.0, 0.0, a],
                        at: [d * a.cos(), d * a.sin(), 0.0],
                    }
                })
                .chain([
                    Placed {
                        patch: Patch::Annulus {
                            r_in: 0.0,
                            r_out: r * 0.95,
                        },
                        rot: [0.0; 3],
                        at: [0.0, 0.0, h],
                    },
                    Placed {
                        patch: Patch::Annulus {
                            r_in: 0.0,
                            r_out: r * 0.95,
                        },
                        rot: [0.0; 3],
                        at: [0.0, 0.0, -h],
                    },
                ])
                .collect()
        }
        "cup" => {
            let (r, h) = (v(0.6, 0.9), v(0.8, 1.2));
            vec![
                placed(Patch::Cylinder { r, h, caps: false }),
                Placed {
                    patch: Patch::Annulus {
                        r_in: 0.0,
                        r_out: r,
                    },
                    rot: [0.0; 3],
                    at: [0.0, 0.0, -h],
                },
            ]
        }
        "gear" => {
            let (r, h, teeth) = (v(0.8, 1.0), v(0.1, 0.25), 8 + (v(0.0, 6.0) as usize));
            let mut g = vec![placed(Patch::Cylinder { r, h, caps: true })];
            for i in 0..teeth {
                let a = std::f32::consts::TAU * i as f32 / teeth as f32;
                g.push(Placed {
                    patch: Patch::Box([0.12, 0.07, h]),
                    rot: [0.0, 0.0, a],
                    at: [(r + 0.1) * a.cos(), (r + 0.1) * a.sin(), 0.0],
                });
            }
            g
        }
        "dumbbell" => {
            let (r, h, s) = (v(0.15, 0.25), v(0.8, 1.2), v(0.4, 0.6));
            vec![
                placed(Patch::Cylinder { r, h, caps: false }),
                Placed {
                    patch: Patch::Sphere { r: s, zmin: -1.0 },
                    rot: [0.0; 3],
                    at: [0.0, 0.0, h],
                },
                Placed {
                    patch: Patch::Sphere { r: s, zmin: -1.0 },
                    rot: [0.0; 3],
                    at: [0.0, 0.0, -h],
                },
            ]
        }
        _ => {
            // wedge: a box and a cone-ish ramp approximated by a tilted plate
            let (a, b, c) = (v(0.9, 1.2), v(0.5, 0.8), v(0.4, 0.7));
            vec![
                placed(Patch::Box([a, b, 0.05])),
                Placed {
                    patch: Patch::Box([a * 1.05, b, 0.04]),
                    rot: [0.0, -(c / a).atan(), 0.0],
                    at: [0.0, 0.0, c / 2.0],
                },
                Placed {
                    patch: Patch::Box([0.04, b, c / 2.0]),
                    rot: [0.0; 3],
                    at: [a, 0.0, c / 2.0],
                },
            ]
        }
    };
    sample_shape(&shape, n, rng)
}

/// The same cloud rotated about z by `angle` (radians).
pub fn rotate_z(cloud: &[P], angle: f32) -> Vec<P> {
    cloud
        .iter()
        .map(|&p| rotate(p, [0.0, 0.0, angle]))
        .collect()
}

/// The same cloud rotated by random angles about x, y and z (an object in a random pose).
pub fn random_pose(cloud: &[P], rng: &mut Rng) -> Vec<P> {
    let tau = std::f32::consts::TAU;
    let r = [
        tau * rng.uniform() as f32,
        tau * rng.uniform() as f32,
        tau * rng.uniform() as f32,
    ];
    cloud.iter().map(|&p| rotate(p, r)).collect()
}

/// What a top-down depth camera sees of a cloud: per cell of a grid over x, y (cell size
/// relative to the extent), the highest point, plus Gaussian noise of sd `noise`.
pub fn top_view(cloud: &[P], cells: usize, noise: f32, rng: &mut Rng) -> Vec<P> {
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for p in cloud {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let size = ((hi[0] - lo[0]).max(hi[1] - lo[1]) / cells as f32).max(1e-6);
    let mut best: std::collections::HashMap<(i32, i32), P> = std::collections::HashMap::new();
    for p in cloud {
        let key = (
            ((p[0] - lo[0]) / size) as i32,
            ((p[1] - lo[1]) / size) as i32,
        );
        let e = best.entry(key).or_insert(*p);
        if p[2] > e[2] {
            *e = *p;
        }
    }
    let mut keys: Vec<_> = best.keys().copied().collect();
    keys.sort();
    keys.into_iter()
        .map(|k| {
            let p = best[&k];
            [p[0], p[1], p[2] + noise * rng.normal() as f32]
        })
        .collect()
}
