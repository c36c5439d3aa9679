//! Triangle meshes: the shape of a part, sampled into point clouds, loaded from OBJ/STL.

use std::path::Path;

use engram_rng::Rng;

/// Why a mesh file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file's extension names no supported format.
    #[error("{0}: unsupported mesh format (use .obj or .stl)")]
    Format(String),
    /// A line or record of the file is malformed.
    #[error("{path}: {what}")]
    Malformed {
        /// The file.
        path: String,
        /// What is wrong, and where.
        what: String,
    },
    /// The mesh has no usable triangle.
    #[error("{0}: the mesh has no triangle of non-zero area")]
    Empty(String),
    /// The file is larger than a mesh file may be.
    #[error("{path}: larger than {FILE_BYTES_MAX} bytes")]
    TooLarge {
        /// The file.
        path: String,
    },
    /// The part would not fit the cell, or is too small for its gripper to see.
    #[error("{path}: the part is {extent_m:.3e} m across or from the origin (after scaling); the cell holds parts of {PART_EXTENT_MIN_M} to {PART_EXTENT_MAX_M} m within {COORD_ABS_MAX_M} m of the origin — check --scale")]
    Size {
        /// The file.
        path: String,
        /// Its largest extent, m.
        extent_m: f64,
    },
}

/// Largest mesh file read, bytes (a path to `/dev/zero` must not fill the memory).
pub const FILE_BYTES_MAX: u64 = 256 << 20;
/// Largest part extent the cell holds, m: its bin is 0.24 × 0.18 m.
pub const PART_EXTENT_MAX_M: f64 = 0.15;
/// Largest coordinate magnitude of a mesh after scaling, m (parts are centred after
/// loading, but f32 must still resolve them where the file puts them).
pub const COORD_ABS_MAX_M: f64 = 10.0;
/// Smallest part extent, m: below it the camera (1 mm pixels) sees nothing.
pub const PART_EXTENT_MIN_M: f64 = 0.002;

/// Reads at most `max` bytes of `path`; more is an error, whatever the file claims to be.
pub fn read_capped(path: &Path, max: u64) -> std::io::Result<Option<Vec<u8>>> {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?
        .take(max + 1)
        .read_to_end(&mut bytes)?;
    Ok((bytes.len() as u64 <= max).then_some(bytes))
}

/// A triangle mesh in metres.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f32; 3]) -> f32 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

impl TriMesh {
    /// Appends another mesh.
    pub fn extend(&mut self, other: &TriMesh) {
        let offset = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]),
        );
    }

    /// Area of each triangle.
    pub fn triangle_areas(&self) -> Vec<f32> {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize]);
                0.5 * norm(cross(sub(b, a), sub(c, a)))
            })
            .collect()
    }

    /// Total surface area, m².
    pub fn area(&self) -> f32 {
        self.triangle_areas().iter().sum()
    }

    /// Axis-aligned bounds (min, max).
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for v in &self.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        (lo, hi)
    }

    /// `n` points on the surface, uniformly by area (each triangle chosen with
    /// probability proportional to its area, then a uniform point inside it).
    pub fn sample_surface(&self, n: usize, rng: &mut Rng) -> Vec<[f32; 3]> {
        let areas = self.triangle_areas();
        let mut cumulative = Vec::with_capacity(areas.len());
        let mut total = 0.0f64;
        for a in &areas {
            total += f64::from(*a);
            cumulative.push(total);
        }
        if total <= 0.0 {
            return Vec::new();
        }
        (0..n)
            .map(|_| {
                let target = rng.uniform() * total;
                let i = cumulative
                    .partition_point(|c| *c < target)
                    .min(areas.len() - 1);
                let [a, b, c] = self.triangles[i].map(|k| self.vertices[k as usize]);
                let (mut r1, mut r2) = (rng.uniform() as f32, rng.uniform() as f32);
                if r1 + r2 > 1.0 {
                    (r1, r2) = (1.0 - r1, 1.0 - r2);
                }
                [0, 1, 2].map(|k| a[k] + r1 * (b[k] - a[k]) + r2 * (c[k] - a[k]))
            })
            .collect()
    }

    fn check(self, path: &str) -> Result<TriMesh, MeshError> {
        let n = self.vertices.len() as u32;
        if let Some(t) = self.triangles.iter().find(|t| t.iter().any(|i| *i >= n)) {
            return Err(MeshError::Malformed {
                path: path.into(),
                what: format!("triangle {t:?} refers to a vertex beyond the {n} defined"),
            });
        }
        if self.vertices.iter().flatten().any(|c| !c.is_finite()) {
            return Err(MeshError::Malformed {
                path: path.into(),
                what: "a vertex coordinate is not finite".into(),
            });
        }
        if self.area() <= 0.0 {
            return Err(MeshError::Empty(path.into()));
        }
        Ok(self)
    }

    /// Loads an OBJ or STL (ASCII or binary) file, scaling coordinates by `scale`
    /// (e.g. 0.001 for millimetre files).
    pub fn load(path: &Path, scale: f32) -> Result<TriMesh, MeshError> {
        let name = path.display().to_string();
        let bytes = read_capped(path, FILE_BYTES_MAX)
            .map_err(|source| MeshError::Io {
                path: name.clone(),
                source,
            })?
            .ok_or_else(|| MeshError::TooLarge { path: name.clone() })?;
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let mut mesh = match ext.as_deref() {
            Some("obj") => parse_obj(&String::from_utf8_lossy(&bytes), &name)?,
            Some("stl") => parse_stl(&bytes, &name)?,
            _ => return Err(MeshError::Format(name)),
        };
        for v in &mut mesh.vertices {
            *v = v.map(|c| c * scale);
        }
        let mesh = mesh.check(&name)?;
        // Far from the origin, f32 cannot tell a part's vertices apart any more.
        let far = mesh
            .vertices
            .iter()
            .flatten()
            .map(|c| f64::from(c.abs()))
            .fold(0.0, f64::max);
        if far > COORD_ABS_MAX_M {
            return Err(MeshError::Size {
                path: name,
                extent_m: far,
            });
        }
        let extent_m = mesh.extent_m();
        if !(PART_EXTENT_MIN_M..=PART_EXTENT_MAX_M).contains(&extent_m) {
            return Err(MeshError::Size {
                path: name,
                extent_m,
            });
        }
        Ok(mesh)
    }

    /// The largest side of the axis-aligned bounding box, m (computed in f64, so even
    /// coordinates near `f32::MAX` give a finite answer).
    pub fn extent_m(&self) -> f64 {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for v in &self.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(f64::from(v[k]));
                hi[k] = hi[k].max(f64::from(v[k]));
            }
        }
        (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max)
    }
}

fn parse_floats<const N: usize>(
    parts: &[&str],
    path: &str,
    line: usize,
) -> Result<[f32; N], MeshError> {
    let mut out = [0.0; N];
    if parts.len() < N {
        return Err(MeshError::Malformed {
            path: path.into(),
            what: format!("line {line}: expected {N} numbers"),
        });
    }
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p.parse().map_err(|_| MeshError::Malformed {
            path: path.into(),
            what: format!("line {line}: {p:?} is not a number"),
        })?;
    }
    Ok(out)
}

/// Parses Wavefront OBJ (`v` and `f` records; polygons are fanned into triangles).
pub fn parse_obj(text: &str, path: &str) -> Result<TriMesh, MeshError> {
    let mut mesh = TriMesh::default();
    for (i, line) in text.lines().enumerate() {
        let parts: Vec<&str> = line.split_whitespace().collect();
        match parts.first() {
            Some(&"v") => mesh
                .vertices
                .push(parse_floats::<3>(&parts[1..], path, i + 1)?),
            Some(&"f") => {
                let n = mesh.vertices.len() as i64;
                let idx: Result<Vec<u32>, MeshError> = parts[1..]
                    .iter()
                    .map(|p| {
                        let first = p.split('/').next().unwrap_or("");
                        let v: i64 = first.parse().map_err(|_| MeshError::Malformed {
                            path: path.into(),
                            what: format!("line {}: bad face index {p:?}", i + 1),
                        })?;
                        let v = if v < 0 { n + v } else { v - 1 };
                        u32::try_from(v).map_err(|_| MeshError::Malformed {
                            path: path.into(),
                            what: format!("line {}: face index {p:?} out of range", i + 1),
                        })
                    })
                    .collect();
                let idx = idx?;
                if idx.len() < 3 {
                    return Err(MeshError::Malformed {
                        path: path.into(),
                        what: format!("line {}: a face needs 3 vertices", i + 1),
                    });
                }
                for k in 1..idx.len() - 1 {
                    mesh.triangles.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok(mesh)
}

/// Parses STL, binary or ASCII.
pub fn parse_stl(bytes: &[u8], path: &str) -> Result<TriMesh, MeshError> {
    // A binary STL may start with "solid" too: its size, 84 + 50 per triangle counted
    // in the header, is what tells.
    let binary_size = bytes
        .get(80..84)
        .and_then(|b| b.try_into().ok())
        .map(|b: [u8; 4]| 84 + 50 * u64::from(u32::from_le_bytes(b)));
    let looks_ascii = bytes.starts_with(b"solid")
        && binary_size != Some(bytes.len() as u64)
        && bytes.windows(5).any(|w| w == b"facet");
    let mut mesh = TriMesh::default();
    if looks_ascii {
        let text = String::from_utf8_lossy(bytes);
        for (i, line) in text.lines().enumerate() {
            let parts: Vec<&str> = line.split_whitespace().collect();
            if parts.first() == Some(&"vertex") {
                mesh.vertices
                    .push(parse_floats::<3>(&parts[1..], path, i + 1)?);
            }
        }
        if mesh.vertices.len() % 3 != 0 {
            return Err(MeshError::Malformed {
                path: path.into(),
                what: format!(
                    "{} vertices do not make whole triangles",
                    mesh.vertices.len()
                ),
            });
        }
    } else {
        let bad = |what: String| MeshError::Malformed {
            path: path.into(),
            what,
        };
        if bytes.len() < 84 {
            return Err(bad(format!(
                "{} bytes is shorter than a binary STL header",
                bytes.len()
            )));
        }
        let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        let expected = 84 + count * 50;
        if bytes.len() < expected {
            return Err(bad(format!(
                "header says {count} triangles ({expected} bytes), file has {}",
                bytes.len()
            )));
        }
        for t in 0..count {
            let rec = &bytes[84 + t * 50..84 + (t + 1) * 50];
            for v in 0..3 {
                let at = 12 + v * 12;
                let c = |k: usize| {
                    f32::from_le_bytes([
                        rec[at + 4 * k],
                        rec[at + 4 * k + 1],
                        rec[at + 4 * k + 2],
                        rec[at + 4 * k + 3],
                    ])
                };
                mesh.vertices.push([c(0), c(1), c(2)]);
            }
        }
    }
    mesh.triangles = (0..mesh.vertices.len() as u32 / 3)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    Ok(mesh)
}
