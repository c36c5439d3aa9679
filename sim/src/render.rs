//! Pictures for people: the heap seen from above (parts coloured apart) next to the
//! depth image, with the planned grasp drawn on both. Pure: returns RGB pixels.

use rapier3d::prelude::*;

use crate::camera::DepthImage;
use crate::cell::Cell;
use crate::pipeline::{GraspPlan, Setup};

/// An RGB image, row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgb {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// 3 bytes per pixel.
    pub data: Vec<u8>,
}

impl Rgb {
    fn new(width: usize, height: usize) -> Rgb {
        Rgb {
            width,
            height,
            data: vec![0; width * height * 3],
        }
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = 3 * (y as usize * self.width + x as usize);
            self.data[i..i + 3].copy_from_slice(&c);
        }
    }

    fn line(&mut self, a: [f32; 2], b: [f32; 2], c: [u8; 3]) {
        let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f32 / n as f32;
            self.put(
                (a[0] + t * (b[0] - a[0])).round() as i64,
                (a[1] + t * (b[1] - a[1])).round() as i64,
                c,
            );
        }
    }
}

fn palette(i: usize) -> [u8; 3] {
    const P: [[u8; 3]; 8] = [
        [230, 159, 0],
        [86, 180, 233],
        [0, 158, 115],
        [240, 228, 66],
        [0, 114, 178],
        [213, 94, 0],
        [204, 121, 167],
        [160, 160, 160],
    ];
    P[i % P.len()]
}

/// Draws the grasp (closing axis and both pads) with `to_px` mapping world x, y to pixels.
fn draw_grasp(
    img: &mut Rgb,
    plan: &GraspPlan,
    setup: &Setup,
    to_px: &dyn Fn(f32, f32) -> [f32; 2],
) {
    let axis = [plan.yaw.cos(), plan.yaw.sin()];
    let across = [-axis[1], axis[0]];
    let d = 0.5 * plan.opening + 0.5 * setup.finger_thickness_m;
    let red = [255, 30, 30];
    let p = |s: f32, u: f32, v: f32| {
        to_px(
            plan.centre[0] + (s * d + u) * axis[0] + v * across[0],
            plan.centre[1] + (s * d + u) * axis[1] + v * across[1],
        )
    };
    img.line(p(-1.0, 0.0, 0.0), p(1.0, 0.0, 0.0), red);
    let (t, w) = (0.5 * setup.finger_thickness_m, 0.5 * setup.finger_width_m);
    for s in [-1.0, 1.0] {
        let corners = [p(s, -t, -w), p(s, t, -w), p(s, t, w), p(s, -t, w)];
        for k in 0..4 {
            img.line(corners[k], corners[(k + 1) % 4], red);
        }
    }
}

/// Side-by-side picture: left the heap from above at `scale`× the depth image's
/// resolution, parts coloured apart; right the depth image (brighter = higher).
pub fn heap_and_depth(
    cell: &Cell,
    depth: &DepthImage,
    plan: Option<&GraspPlan>,
    setup: &Setup,
    scale: usize,
) -> Rgb {
    let (w, h) = (depth.width * scale, depth.height * scale);
    let mut img = Rgb::new(2 * w + 8, h);
    let query = cell.world.query_pipeline();
    let px = depth.pixel_m / scale as f32;
    let top = 0.5f32;
    let parts = cell.parts();
    for r in 0..h {
        for c in 0..w {
            let x = depth.x0 + (c as f32 + 0.5) * px;
            let y = depth.y0 + (r as f32 + 0.5) * px;
            let ray = Ray::new(Vector::new(x, y, top), Vector::new(0.0, 0.0, -1.0));
            let colour = match query.cast_ray(&ray, 1.0, true) {
                None => [20, 20, 20],
                Some((collider, toi)) => {
                    let z = top - toi;
                    let shade = (0.55 + 4.0 * z).clamp(0.4, 1.0);
                    let body = cell.world.colliders[collider].parent();
                    let base = match parts.iter().position(|p| Some(p.0) == body) {
                        Some(i) => palette(i),
                        None => [90, 90, 100],
                    };
                    base.map(|v| (f32::from(v) * shade) as u8)
                }
            };
            img.put(c as i64, (h - 1 - r) as i64, colour);
        }
    }
    let hmax = depth
        .heights
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.01f32, f32::max);
    for r in 0..h {
        for c in 0..w {
            let v = depth.at(r / scale, c / scale);
            let g = if v.is_finite() {
                (255.0 * (v / hmax).clamp(0.0, 1.0)) as u8
            } else {
                0
            };
            img.put((w + 8 + c) as i64, (h - 1 - r) as i64, [g, g, g]);
        }
    }
    if let Some(plan) = plan {
        let left = |x: f32, y: f32| [(x - depth.x0) / px, h as f32 - 1.0 - (y - depth.y0) / px];
        let right = |x: f32, y: f32| {
            [
                (w + 8) as f32 + (x - depth.x0) / px,
                h as f32 - 1.0 - (y - depth.y0) / px,
            ]
        };
        draw_grasp(&mut img, plan, setup, &left);
        draw_grasp(&mut img, plan, setup, &right);
    }
    img
}
