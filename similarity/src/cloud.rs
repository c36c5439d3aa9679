//! Point clouds: validation, normalisation, subsampling, and file readers (PLY ascii and
//! binary, XYZ, CSV).

use std::path::Path;

use engram_rng::Rng;

/// Fewest points a cloud must have to describe a shape.
pub const CLOUD_POINTS_MIN: usize = 16;
/// Most points read from a file before subsampling.
pub const FILE_POINTS_MAX: usize = 20_000_000;

/// What is wrong with a cloud or its file.
#[derive(Debug, thiserror::Error)]
pub enum CloudError {
    /// The file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file is larger than a cloud file may be.
    #[error("{path}: larger than {FILE_BYTES_MAX} bytes")]
    TooLarge {
        /// The file.
        path: String,
    },
    /// The file is not a cloud in a format we read.
    #[error("{path}: {what}")]
    Malformed {
        /// The file.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// Too few points.
    #[error("a cloud needs at least {CLOUD_POINTS_MIN} points, got {0}")]
    TooSmall(usize),
    /// A coordinate is NaN or infinite.
    #[error("point {index} has a non-finite coordinate")]
    NotFinite {
        /// Its index.
        index: usize,
    },
    /// A coordinate lies beyond [`COORD_ABS_MAX_M`] (f32 no longer resolves the shape).
    #[error("point {index} lies more than {COORD_ABS_MAX_M} units from the origin")]
    TooFar {
        /// The point.
        index: usize,
    },
    /// All points coincide.
    #[error("all points coincide: a cloud needs extent")]
    Degenerate,
}

/// Checks that a cloud is usable: enough points, all finite, some extent.
pub fn validate(points: &[[f32; 3]]) -> Result<(), CloudError> {
    if points.len() < CLOUD_POINTS_MIN {
        return Err(CloudError::TooSmall(points.len()));
    }
    if let Some(index) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(CloudError::NotFinite { index });
    }
    if let Some(index) = points
        .iter()
        .position(|p| p.iter().any(|c| f64::from(c.abs()) > COORD_ABS_MAX_M))
    {
        return Err(CloudError::TooFar { index });
    }
    let first = points[0];
    if points.iter().all(|p| p == &first) {
        return Err(CloudError::Degenerate);
    }
    Ok(())
}

/// The mean of a non-empty cloud's points.
fn centroid(points: &[[f32; 3]]) -> [f64; 3] {
    let n = points.len() as f64;
    let mut c = [0.0f64; 3];
    for p in points {
        for k in 0..3 {
            c[k] += f64::from(p[k]) / n;
        }
    }
    c
}

/// The size of a cloud in its own units: the RMS distance of its points to their
/// centroid. What [`normalise`] removes, so similarity can weigh it back in (see
/// `compare::with_size`). `None` for an empty, degenerate or non-finite cloud.
pub fn size(points: &[[f32; 3]]) -> Option<f32> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let c = centroid(points);
    let ms: f64 = points
        .iter()
        .map(|p| {
            (0..3)
                .map(|k| (f64::from(p[k]) - c[k]).powi(2))
                .sum::<f64>()
        })
        .sum::<f64>()
        / n;
    let r = ms.sqrt() as f32;
    (r.is_finite() && r > 0.0).then_some(r)
}

/// Centres the cloud on its centroid and scales it into the unit sphere.
pub fn normalise(points: &[[f32; 3]]) -> Result<Vec<[f32; 3]>, CloudError> {
    validate(points)?;
    let c = centroid(points);
    let r = points
        .iter()
        .map(|p| {
            (0..3)
                .map(|k| (f64::from(p[k]) - c[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max);
    if r <= 0.0 {
        return Err(CloudError::Degenerate);
    }
    Ok(points
        .iter()
        .map(|p| [0, 1, 2].map(|k| ((f64::from(p[k]) - c[k]) / r) as f32))
        .collect())
}

/// Exactly `n` points: a seeded random subset without replacement (or, for a smaller
/// cloud, every point then random repeats).
pub fn resample(points: &[[f32; 3]], n: usize, rng: &mut Rng) -> Vec<[f32; 3]> {
    if points.len() >= n {
        let mut idx: Vec<usize> = (0..points.len()).collect();
        for i in 0..n {
            let j = i + rng.below(points.len() - i);
            idx.swap(i, j);
        }
        idx[..n].iter().map(|&i| points[i]).collect()
    } else {
        let mut out = points.to_vec();
        while out.len() < n {
            out.push(points[rng.below(points.len())]);
        }
        out
    }
}

/// The canonical input of every similarity method: validated, resampled to `n` points
/// (seeded), normalised into the unit sphere.
pub fn prepare(points: &[[f32; 3]], n: usize, seed: u64) -> Result<Vec<[f32; 3]>, CloudError> {
    validate(points)?;
    normalise(&resample(points, n, &mut Rng::derive(seed, 0xC10D)))
}

fn malformed(path: &str, what: impl Into<String>) -> CloudError {
    CloudError::Malformed {
        path: path.into(),
        what: what.into(),
    }
}

/// Largest coordinate magnitude of a cloud, in its file's units (clouds are normalised,
/// so metres and millimetres both work): far beyond, f32 cannot tell its points apart.
pub const COORD_ABS_MAX_M: f64 = 1e6;

/// Largest cloud file read, bytes (a path to `/dev/zero` must not fill the memory).
pub const FILE_BYTES_MAX: u64 = 256 << 20;

/// Reads at most `max` bytes of `path`; `None` when it holds more.
fn read_capped(path: &Path, max: u64) -> std::io::Result<Option<Vec<u8>>> {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?
        .take(max + 1)
        .read_to_end(&mut bytes)?;
    Ok((bytes.len() as u64 <= max).then_some(bytes))
}

/// Reads a cloud from a `.ply` (ascii or binary little/big endian), `.xyz`, `.txt` or
/// `.csv` file. Only x, y, z are used.
pub fn read(path: &Path) -> Result<Vec<[f32; 3]>, CloudError> {
    let name = path.display().to_string();
    let bytes = read_capped(path, FILE_BYTES_MAX)
        .map_err(|source| CloudError::Io {
            path: name.clone(),
            source,
        })?
        .ok_or_else(|| CloudError::TooLarge { path: name.clone() })?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let points = match ext.as_deref() {
        Some("ply") => parse_ply(&bytes, &name)?,
        Some("xyz") | Some("txt") | Some("csv") => {
            parse_xyz(&String::from_utf8_lossy(&bytes), &name)?
        }
        _ => {
            return Err(malformed(
                &name,
                "unsupported cloud format (use .ply, .xyz or .csv)",
            ))
        }
    };
    validate(&points)?;
    Ok(points)
}

/// Parses whitespace- or comma-separated `x y z [more…]` lines; `#` comments and a
/// header line of names are skipped.
pub fn parse_xyz(text: &str, path: &str) -> Result<Vec<[f32; 3]>, CloudError> {
    let mut points = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|f| !f.is_empty())
            .collect();
        if fields.len() < 3 {
            return Err(malformed(path, format!("line {}: expected x y z", i + 1)));
        }
        let parsed: Result<Vec<f32>, _> = fields[..3].iter().map(|f| f.parse::<f32>()).collect();
        match parsed {
            Ok(v) => points.push([v[0], v[1], v[2]]),
            Err(_) if points.is_empty() && i == 0 => continue, // a header
            Err(_) => {
                return Err(malformed(
                    path,
                    format!("line {}: {:?} is not three numbers", i + 1, line),
                ))
            }
        }
        if points.len() > FILE_POINTS_MAX {
            return Err(malformed(
                path,
                format!("more than {FILE_POINTS_MAX} points"),
            ));
        }
    }
    Ok(points)
}

#[derive(Clone, Copy)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Ty {
    fn parse(s: &str) -> Option<Ty> {
        Some(match s {
            "char" | "int8" => Ty::I8,
            "uchar" | "uint8" => Ty::U8,
            "short" | "int16" => Ty::I16,
            "ushort" | "uint16" => Ty::U16,
            "int" | "int32" => Ty::I32,
            "uint" | "uint32" => Ty::U32,
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::F64 => 8,
        }
    }
    fn read(self, b: &[u8], little: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if little {
                    <$t>::from_le_bytes(a)
                } else {
                    <$t>::from_be_bytes(a)
                }) as f64
            }};
        }
        match self {
            Ty::I8 => f64::from(b[0] as i8),
            Ty::U8 => f64::from(b[0]),
            Ty::I16 => get!(i16, 2),
            Ty::U16 => get!(u16, 2),
            Ty::I32 => get!(i32, 4),
            Ty::U32 => get!(u32, 4),
            Ty::F32 => get!(f32, 4),
            Ty::F64 => get!(f64, 8),
        }
    }
}

/// Parses the vertex element of a PLY file.
pub fn parse_ply(bytes: &[u8], path: &str) -> Result<Vec<[f32; 3]>, CloudError> {
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| malformed(path, "no end_header"))?;
    let header = String::from_utf8_lossy(&bytes[..end]);
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(malformed(
            path,
            "not a PLY file (first line is not \"ply\")",
        ));
    }
    let mut format = None;
    let mut vertex_count = None;
    let mut props: Vec<(String, Ty)> = Vec::new();
    let mut in_vertex = false;
    for line in lines {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f.as_slice() {
            ["format", fmt, ..] => format = Some(fmt.to_string()),
            ["element", "vertex", n] => {
                vertex_count = Some(
                    n.parse::<usize>()
                        .map_err(|_| malformed(path, format!("bad vertex count {n:?}")))?,
                );
                in_vertex = true;
            }
            ["element", ..] => in_vertex = false,
            ["property", "list", ..] if in_vertex => {
                return Err(malformed(path, "list property in the vertex element"))
            }
            ["property", ty, name] if in_vertex => {
                let ty = Ty::parse(ty)
                    .ok_or_else(|| malformed(path, format!("unknown property type {ty:?}")))?;
                props.push((name.to_string(), ty));
            }
            _ => {}
        }
    }
    let n = vertex_count.ok_or_else(|| malformed(path, "no vertex element"))?;
    if n > FILE_POINTS_MAX {
        return Err(malformed(
            path,
            format!("{n} vertices exceed the limit of {FILE_POINTS_MAX}"),
        ));
    }
    let pos = |name: &str| {
        props
            .iter()
            .position(|(p, _)| p == name)
            .ok_or_else(|| malformed(path, format!("no {name} property")))
    };
    let (ix, iy, iz) = (pos("x")?, pos("y")?, pos("z")?);
    let mut body = &bytes[end + 10..];
    if body.first() == Some(&b'\r') {
        body = &body[1..];
    }
    if body.first() == Some(&b'\n') {
        body = &body[1..];
    }
    let mut points = Vec::with_capacity(n);
    match format.as_deref() {
        Some("ascii") => {
            let text = String::from_utf8_lossy(body);
            for (i, line) in text
                .lines()
                .filter(|l| !l.trim().is_empty())
                .take(n)
                .enumerate()
            {
                let v: Vec<f64> = line
                    .split_whitespace()
                    .map(|t| t.parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| malformed(path, format!("vertex {i}: not numbers")))?;
                if v.len() < props.len() {
                    return Err(malformed(
                        path,
                        format!(
                            "vertex {i}: {} values for {} properties",
                            v.len(),
                            props.len()
                        ),
                    ));
                }
                points.push([v[ix] as f32, v[iy] as f32, v[iz] as f32]);
            }
        }
        Some(fmt @ ("binary_little_endian" | "binary_big_endian")) => {
            let little = fmt == "binary_little_endian";
            let stride: usize = props.iter().map(|(_, t)| t.size()).sum();
            let offsets: Vec<usize> = props
                .iter()
                .scan(0, |o, (_, t)| {
                    let here = *o;
                    *o += t.size();
                    Some(here)
                })
                .collect();
            if body.len() < n * stride {
                return Err(malformed(
                    path,
                    format!(
                        "{n} vertices need {} bytes, the file has {}",
                        n * stride,
                        body.len()
                    ),
                ));
            }
            for i in 0..n {
                let rec = &body[i * stride..];
                let get = |k: usize| props[k].1.read(&rec[offsets[k]..], little) as f32;
                points.push([get(ix), get(iy), get(iz)]);
            }
        }
        other => return Err(malformed(path, format!("unknown PLY format {other:?}"))),
    }
    if points.len() != n {
        return Err(malformed(
            path,
            format!("header says {n} vertices, found {}", points.len()),
        ));
    }
    Ok(points)
}

/// Writes an ascii PLY (for examples and the vision publisher).
pub fn to_ply_ascii(points: &[[f32; 3]]) -> String {
    let mut s = format!("ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n", points.len());
    for p in points {
        s.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    s
}
