//! A top-down depth camera: an orthographic height map by ray casting, with sensor noise.

use engram_rng::Rng;
use rapier3d::prelude::*;

use crate::cell::Cell;

/// Camera settings. The image covers the bin's outer footprint.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// Pixels across (x).
    pub width_px: usize,
    /// Pixels down (y).
    pub height_px: usize,
    /// Height of the sensor above the bin floor, m.
    pub sensor_height_m: f32,
    /// Gaussian depth noise sd, m.
    pub depth_noise_m: f32,
    /// Probability that a pixel returns nothing.
    pub dropout: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            width_px: 160,
            height_px: 120,
            sensor_height_m: 0.5,
            depth_noise_m: 0.0005,
            dropout: 0.003,
        }
    }
}

/// A height map: height above the bin floor per pixel (NaN = no return), row-major,
/// row 0 at the smallest y.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// World x of the left edge of column 0, m.
    pub x0: f32,
    /// World y of the lower edge of row 0, m.
    pub y0: f32,
    /// Pixel size, m.
    pub pixel_m: f32,
    /// Heights, m.
    pub heights: Vec<f32>,
}

impl DepthImage {
    /// Height at (row, column).
    pub fn at(&self, row: usize, col: usize) -> f32 {
        self.heights[row * self.width + col]
    }

    /// World (x, y) of a pixel centre.
    pub fn world_xy(&self, row: usize, col: usize) -> [f32; 2] {
        [
            self.x0 + (col as f32 + 0.5) * self.pixel_m,
            self.y0 + (row as f32 + 0.5) * self.pixel_m,
        ]
    }

    /// Pixel (row, column) of a world point, if inside the image.
    pub fn pixel_of(&self, x: f32, y: f32) -> Option<(usize, usize)> {
        let c = ((x - self.x0) / self.pixel_m).floor();
        let r = ((y - self.y0) / self.pixel_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((r as usize, c as usize))
    }

    /// The point cloud the camera sees (valid pixels above the floor by `min_height_m`).
    pub fn point_cloud(&self, min_height_m: f32) -> Vec<[f32; 3]> {
        let mut cloud = Vec::new();
        for r in 0..self.height {
            for c in 0..self.width {
                let h = self.at(r, c);
                if h.is_finite() && h > min_height_m {
                    let [x, y] = self.world_xy(r, c);
                    cloud.push([x, y, h]);
                }
            }
        }
        cloud
    }
}

/// Renders the depth image of the cell (parts and bin; no gripper is present between
/// attempts).
pub fn capture(cell: &Cell, config: &CameraConfig, rng: &mut Rng) -> DepthImage {
    let [hx, hy] = cell.config().bin_half_extents_m;
    let (ex, ey) = (hx + 0.02, hy + 0.02);
    let pixel_m = (2.0 * ex / config.width_px as f32).max(2.0 * ey / config.height_px as f32);
    let (x0, y0) = (
        -pixel_m * config.width_px as f32 / 2.0,
        -pixel_m * config.height_px as f32 / 2.0,
    );
    let world = &cell.world;
    let top = config.sensor_height_m;
    let (w, h) = (config.width_px, config.height_px);
    let mut heights = vec![f32::NAN; w * h];
    // Rays in two bands of rows on two threads; the noise is added afterwards in pixel
    // order, so the image does not depend on the split.
    let cast_rows = |rows: std::ops::Range<usize>, out: &mut [f32]| {
        let query = world.query_pipeline();
        for (k, r) in rows.enumerate() {
            for c in 0..w {
                let x = x0 + (c as f32 + 0.5) * pixel_m;
                let y = y0 + (r as f32 + 0.5) * pixel_m;
                let ray = Ray::new(Vector::new(x, y, top), Vector::new(0.0, 0.0, -1.0));
                if let Some((_, toi)) = query.cast_ray(&ray, 2.0 * top, true) {
                    out[k * w + c] = top - toi;
                }
            }
        }
    };
    let half = h / 2;
    let (lower, upper) = heights.split_at_mut(half * w);
    std::thread::scope(|scope| {
        scope.spawn(|| cast_rows(half..h, upper));
        cast_rows(0..half, lower);
    });
    for v in &mut heights {
        if rng.uniform() < config.dropout {
            *v = f32::NAN;
        } else {
            *v += config.depth_noise_m * rng.normal() as f32;
        }
    }
    DepthImage {
        width: config.width_px,
        height: config.height_px,
        x0,
        y0,
        pixel_m,
        heights,
    }
}
