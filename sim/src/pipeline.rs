//! The black box being tuned: a 9-parameter grasp pipeline that looks only at the depth
//! image (never at the simulator's ground truth) and proposes one parallel-jaw grasp.
//!
//! Steps: smooth the height map; keep the top band of the heap inside the bin's region
//! of interest; split it into regions at depth edges; drop small regions; for each,
//! take the narrow principal axis as the closing direction, check that the contact
//! normals at both ends oppose within the friction cone and that both finger pads have
//! free space beneath them; rank by height; return the best grasp.

use crate::camera::DepthImage;

/// One tunable parameter: name, unit, physical range, and what it does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamInfo {
    /// Name.
    pub name: &'static str,
    /// Unit of the physical value.
    pub unit: &'static str,
    /// Physical value at unit 0.
    pub low: f64,
    /// Physical value at unit 1.
    pub high: f64,
    /// What it controls.
    pub doc: &'static str,
}

/// The nine parameters, in vector order.
pub const PARAMS: [ParamInfo; 9] = [
    ParamInfo {
        name: "edge_threshold",
        unit: "m",
        low: 0.001,
        high: 0.02,
        doc: "height step that separates two regions",
    },
    ParamInfo {
        name: "smoothing_sigma",
        unit: "px",
        low: 0.0,
        high: 3.0,
        doc: "Gaussian smoothing of the height map",
    },
    ParamInfo {
        name: "top_band",
        unit: "m",
        low: 0.004,
        high: 0.06,
        doc: "only pixels this close to the heap's top are considered",
    },
    ParamInfo {
        name: "min_region_area",
        unit: "px",
        low: 4.0,
        high: 300.0,
        doc: "smallest region that can be grasped",
    },
    ParamInfo {
        name: "cone_half_angle",
        unit: "deg",
        low: 5.0,
        high: 60.0,
        doc: "how far contact normals may deviate from the closing axis",
    },
    ParamInfo {
        name: "grasp_depth",
        unit: "m",
        low: 0.0,
        high: 0.04,
        doc: "finger-tip depth below the region's top",
    },
    ParamInfo {
        name: "opening_margin",
        unit: "m",
        low: 0.0,
        high: 0.025,
        doc: "added to the measured width on each side",
    },
    ParamInfo {
        name: "finger_clearance",
        unit: "m",
        low: 0.0,
        high: 0.04,
        doc: "free depth required under each finger pad (bin walls included)",
    },
    ParamInfo {
        name: "centre_weight",
        unit: "",
        low: 0.0,
        high: 1.0,
        doc: "grasp centre: 0 = region centroid, 1 = its highest point",
    },
];

/// Physical parameter values of the pipeline, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspParams {
    /// Values in [`PARAMS`] order.
    pub values: [f64; 9],
}

/// A parameter vector that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// Not nine values.
    #[error("the grasp pipeline takes 9 parameters, got {0}")]
    Count(usize),
    /// A unit value outside [0, 1].
    #[error("parameter {name} = {value} is outside [0, 1]")]
    UnitRange {
        /// The parameter.
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// A physical value outside its range.
    #[error("parameter {name} = {value} {unit} is outside [{low}, {high}]")]
    PhysicalRange {
        /// The parameter.
        name: &'static str,
        /// The value.
        value: f64,
        /// Its unit.
        unit: &'static str,
        /// Range low.
        low: f64,
        /// Range high.
        high: f64,
    },
}

impl GraspParams {
    /// From unit-cube values.
    pub fn from_unit(unit: &[f64]) -> Result<GraspParams, ParamError> {
        if unit.len() != 9 {
            return Err(ParamError::Count(unit.len()));
        }
        let mut values = [0.0; 9];
        for (i, (u, p)) in unit.iter().zip(PARAMS).enumerate() {
            if !(0.0..=1.0).contains(u) {
                return Err(ParamError::UnitRange {
                    name: p.name,
                    value: *u,
                });
            }
            values[i] = p.low + u * (p.high - p.low);
        }
        Ok(GraspParams { values })
    }

    /// From physical values.
    pub fn from_physical(values: &[f64]) -> Result<GraspParams, ParamError> {
        if values.len() != 9 {
            return Err(ParamError::Count(values.len()));
        }
        let mut out = [0.0; 9];
        for (i, (v, p)) in values.iter().zip(PARAMS).enumerate() {
            let tol = 1e-9 * (p.high - p.low);
            if !(v.is_finite() && *v >= p.low - tol && *v <= p.high + tol) {
                return Err(ParamError::PhysicalRange {
                    name: p.name,
                    value: *v,
                    unit: p.unit,
                    low: p.low,
                    high: p.high,
                });
            }
            out[i] = v.clamp(p.low, p.high);
        }
        Ok(GraspParams { values: out })
    }

    /// The unit-cube form.
    pub fn to_unit(&self) -> [f64; 9] {
        let mut u = [0.0; 9];
        for (i, p) in PARAMS.iter().enumerate() {
            u[i] = (self.values[i] - p.low) / (p.high - p.low);
        }
        u
    }

    fn get(&self, i: usize) -> f32 {
        self.values[i] as f32
    }
}

/// Fixed facts about the gripper and the cell the pipeline is configured with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    /// Widest opening of the jaws, m.
    pub opening_max_m: f32,
    /// Finger pad thickness along the closing axis, m.
    pub finger_thickness_m: f32,
    /// Finger pad width across the closing axis, m.
    pub finger_width_m: f32,
    /// Region of interest: the bin's inner half-extents, m.
    pub roi_half_extents_m: [f32; 2],
    /// Heights below this are the bin floor, m.
    pub floor_m: f32,
}

/// One planned grasp: where to close the jaws and how wide to open them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspPlan {
    /// Centre of the jaws, world x, y (m).
    pub centre: [f32; 2],
    /// Height of the finger tips when closing, m above the floor.
    pub tip_z: f32,
    /// Angle of the closing axis about z, rad.
    pub yaw: f32,
    /// Distance between the pads when open, m.
    pub opening: f32,
    /// Top of the region grasped, m.
    pub region_top: f32,
}

/// Why no grasp was proposed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoGrasp {
    /// Nothing above the floor in the region of interest.
    #[error("the bin looks empty")]
    Empty,
    /// Regions existed but none passed the checks.
    #[error("no grasp: {regions} regions, {small} too small, {wide} too wide, {cone} failed the friction cone, {blocked} blocked pads")]
    Rejected {
        /// Regions found.
        regions: usize,
        /// Smaller than the minimum area.
        small: usize,
        /// Wider than the gripper.
        wide: usize,
        /// Contact normals outside the cone.
        cone: usize,
        /// Pads without clearance.
        blocked: usize,
    },
}

fn smooth(img: &DepthImage, sigma: f32) -> Vec<f32> {
    if sigma < 0.3 {
        return img.heights.clone();
    }
    let radius = (2.5 * sigma).ceil() as isize;
    let kernel: Vec<f32> = (-radius..=radius)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let (w, h) = (img.width as isize, img.height as isize);
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![f32::NAN; src.len()];
        for r in 0..h {
            for c in 0..w {
                let (mut acc, mut norm) = (0.0, 0.0);
                for (k, kv) in kernel.iter().enumerate() {
                    let o = k as isize - radius;
                    let (rr, cc) = if horizontal { (r, c + o) } else { (r + o, c) };
                    if rr < 0 || cc < 0 || rr >= h || cc >= w {
                        continue;
                    }
                    let v = src[(rr * w + cc) as usize];
                    if v.is_finite() {
                        acc += kv * v;
                        norm += kv;
                    }
                }
                if norm > 0.0 {
                    out[(r * w + c) as usize] = acc / norm;
                }
            }
        }
        out
    };
    let once = pass(&img.heights, true);
    pass(&once, false)
}

struct Region {
    pixels: Vec<usize>,
    top: f32,
    top_pixel: usize,
}

/// Proposes the best grasp on the depth image, or says why there is none.
pub fn plan(img: &DepthImage, params: &GraspParams, setup: &Setup) -> Result<GraspPlan, NoGrasp> {
    let (w, h) = (img.width, img.height);
    let heights = smooth(img, params.get(1));
    let roi = |i: usize| {
        let [x, y] = img.world_xy(i / w, i % w);
        x.abs() <= setup.roi_half_extents_m[0] && y.abs() <= setup.roi_half_extents_m[1]
    };
    let object = |i: usize| heights[i].is_finite() && heights[i] > setup.floor_m && roi(i);
    let top = (0..w * h)
        .filter(|&i| object(i))
        .map(|i| heights[i])
        .fold(f32::NEG_INFINITY, f32::max);
    if !top.is_finite() {
        return Err(NoGrasp::Empty);
    }
    let band_floor = top - params.get(2);
    let in_band = |i: usize| object(i) && heights[i] >= band_floor;
    let edge = params.get(0);

    // Connected components at depth edges (4-neighbourhood).
    let mut label = vec![usize::MAX; w * h];
    let mut regions: Vec<Region> = Vec::new();
    for start in 0..w * h {
        if label[start] != usize::MAX || !in_band(start) {
            continue;
        }
        let id = regions.len();
        let mut stack = vec![start];
        label[start] = id;
        let mut region = Region {
            pixels: Vec::new(),
            top: f32::NEG_INFINITY,
            top_pixel: start,
        };
        while let Some(i) = stack.pop() {
            region.pixels.push(i);
            if heights[i] > region.top {
                region.top = heights[i];
                region.top_pixel = i;
            }
            let (r, c) = (i / w, i % w);
            let mut visit = |j: usize| {
                if label[j] == usize::MAX && in_band(j) && (heights[j] - heights[i]).abs() < edge {
                    label[j] = id;
                    stack.push(j);
                }
            };
            if r > 0 {
                visit(i - w);
            }
            if r + 1 < h {
                visit(i + w);
            }
            if c > 0 {
                visit(i - 1);
            }
            if c + 1 < w {
                visit(i + 1);
            }
        }
        regions.push(region);
    }
    let n_regions = regions.len();
    let (mut small, mut wide, mut cone, mut blocked) = (0, 0, 0, 0);
    regions.sort_by(|a, b| {
        b.top
            .total_cmp(&a.top)
            .then(b.pixels.len().cmp(&a.pixels.len()))
    });
    let cos_cone = (params.get(4).to_radians()).cos();
    for region in &regions {
        if (region.pixels.len() as f32) < params.get(3) {
            small += 1;
            continue;
        }
        let id = label[region.pixels[0]];
        let pts: Vec<[f32; 2]> = region
            .pixels
            .iter()
            .map(|&i| img.world_xy(i / w, i % w))
            .collect();
        let n = pts.len() as f32;
        let (mx, my) = (
            pts.iter().map(|p| p[0]).sum::<f32>() / n,
            pts.iter().map(|p| p[1]).sum::<f32>() / n,
        );
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        for p in &pts {
            let (dx, dy) = (p[0] - mx, p[1] - my);
            sxx += dx * dx;
            syy += dy * dy;
            sxy += dx * dy;
        }
        // Minor principal axis: the closing direction.
        let major = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let top_xy = img.world_xy(region.top_pixel / w, region.top_pixel % w);
        let cw = params.get(8);
        let centre = [
            (1.0 - cw) * mx + cw * top_xy[0],
            (1.0 - cw) * my + cw * top_xy[1],
        ];
        let mut verdict = Verdict::Cone;
        for tilt_deg in [0.0f32, 15.0, -15.0, 30.0, -30.0] {
            let yaw = major + std::f32::consts::FRAC_PI_2 + tilt_deg.to_radians();
            verdict = check_axis(
                img, &heights, &label, id, centre, yaw, region.top, params, setup, cos_cone,
            );
            if let Verdict::Grasp(plan) = verdict {
                return Ok(plan);
            }
        }
        match verdict {
            Verdict::Wide => wide += 1,
            Verdict::Cone => cone += 1,
            Verdict::Blocked => blocked += 1,
            Verdict::Grasp(_) => {}
        }
    }
    Err(NoGrasp::Rejected {
        regions: n_regions,
        small,
        wide,
        cone,
        blocked,
    })
}

enum Verdict {
    Grasp(GraspPlan),
    Wide,
    Cone,
    Blocked,
}

#[allow(clippy::too_many_arguments)]
fn check_axis(
    img: &DepthImage,
    heights: &[f32],
    label: &[usize],
    id: usize,
    centre: [f32; 2],
    yaw: f32,
    region_top: f32,
    params: &GraspParams,
    setup: &Setup,
    cos_cone: f32,
) -> Verdict {
    let w = img.width;
    let axis = [yaw.cos(), yaw.sin()];
    let step = 0.5 * img.pixel_m;
    let in_region = |x: f32, y: f32| {
        img.pixel_of(x, y)
            .is_some_and(|(r, c)| label[r * w + c] == id)
    };
    // Walk out from the centre to the region's boundary on both sides.
    let mut ends = [0.0f32; 2];
    for (k, sign) in [1.0f32, -1.0].into_iter().enumerate() {
        let mut t = 0.0;
        while t < setup.opening_max_m
            && in_region(
                centre[0] + sign * t * axis[0],
                centre[1] + sign * t * axis[1],
            )
        {
            t += step;
        }
        ends[k] = t;
    }
    let width = ends[0] + ends[1];
    let margin = params.get(6);
    let opening = width + 2.0 * margin;
    if width < img.pixel_m || opening > setup.opening_max_m {
        return Verdict::Wide;
    }
    // Outward normals at both contacts from the height gradient (−∇h points outward).
    let gradient = |x: f32, y: f32| -> Option<[f32; 2]> {
        let (r, c) = img.pixel_of(x, y)?;
        if r == 0 || c == 0 || r + 1 >= img.height || c + 1 >= w {
            return None;
        }
        let at = |rr: usize, cc: usize| heights[rr * w + cc];
        let gx = at(r, c + 1) - at(r, c - 1);
        let gy = at(r + 1, c) - at(r - 1, c);
        (gx.is_finite() && gy.is_finite()).then_some([-gx, -gy])
    };
    for (k, sign) in [1.0f32, -1.0].into_iter().enumerate() {
        let t = ends[k] - step;
        let Some(n) = gradient(
            centre[0] + sign * t * axis[0],
            centre[1] + sign * t * axis[1],
        ) else {
            return Verdict::Cone;
        };
        let len = (n[0] * n[0] + n[1] * n[1]).sqrt();
        if len < 1e-6 || (sign * (n[0] * axis[0] + n[1] * axis[1])) / len < cos_cone {
            return Verdict::Cone;
        }
    }
    // Finger pads: free space under each, down to `finger_clearance` below the top.
    let shift = 0.5 * (ends[0] - ends[1]);
    let mid = [centre[0] + shift * axis[0], centre[1] + shift * axis[1]];
    let free_below = region_top - params.get(7);
    let across = [-axis[1], axis[0]];
    for sign in [1.0f32, -1.0] {
        let d = 0.5 * opening + 0.5 * setup.finger_thickness_m;
        let pad = [mid[0] + sign * d * axis[0], mid[1] + sign * d * axis[1]];
        let mut u = -0.5 * setup.finger_thickness_m;
        while u <= 0.5 * setup.finger_thickness_m {
            let mut v = -0.5 * setup.finger_width_m;
            while v <= 0.5 * setup.finger_width_m {
                let (x, y) = (
                    pad[0] + u * axis[0] + v * across[0],
                    pad[1] + u * axis[1] + v * across[1],
                );
                match img.pixel_of(x, y) {
                    None => return Verdict::Blocked,
                    Some((r, c)) => {
                        let hh = heights[r * w + c];
                        if hh.is_finite() && hh > free_below {
                            return Verdict::Blocked;
                        }
                    }
                }
                v += img.pixel_m;
            }
            u += img.pixel_m;
        }
    }
    let tip_z = (region_top - params.get(5)).max(setup.floor_m * 0.5);
    Verdict::Grasp(GraspPlan {
        centre: mid,
        tip_z,
        yaw,
        opening,
        region_top,
    })
}
