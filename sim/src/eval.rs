//! One evaluation of the black box: K grasp attempts on one heap → a success rate.

use engram_rng::Rng;

use crate::camera::{capture, CameraConfig, DepthImage};
use crate::cell::{Cell, CellConfig};
use crate::gripper::{execute, GripperConfig, Outcome};
use crate::parts::Part;
use crate::pipeline::{plan, GraspParams, GraspPlan, Setup};

/// Everything about the simulated cell. Built once, then immutable.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SimConfig {
    /// The bin and heap.
    pub cell: CellConfig,
    /// The depth camera.
    pub camera: CameraConfig,
    /// The gripper.
    pub gripper: GripperConfig,
}

impl SimConfig {
    /// What the grasp pipeline is told about the cell and gripper.
    pub fn setup(&self) -> Setup {
        Setup {
            opening_max_m: self.gripper.opening_max_m,
            finger_thickness_m: self.gripper.finger_thickness_m,
            finger_width_m: self.gripper.finger_width_m,
            roi_half_extents_m: self.cell.bin_half_extents_m,
            floor_m: 0.003,
        }
    }
}

/// One grasp attempt: the plan, if any, and how it ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Attempt {
    /// The grasp the pipeline chose.
    pub plan: Option<GraspPlan>,
    /// The outcome.
    pub outcome: Outcome,
    /// Physics steps it took.
    pub steps: usize,
}

/// The result of one evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Percentage of successful attempts.
    pub score: f64,
    /// Successful attempts.
    pub successes: u32,
    /// Every attempt, in order.
    pub attempts: Vec<Attempt>,
    /// Physics steps, settling included.
    pub steps: usize,
}

fn heap_top(img: &DepthImage, setup: &Setup) -> f32 {
    let mut top = setup.floor_m;
    for r in 0..img.height {
        for c in 0..img.width {
            let [x, y] = img.world_xy(r, c);
            let h = img.at(r, c);
            if h.is_finite()
                && x.abs() <= setup.roi_half_extents_m[0]
                && y.abs() <= setup.roi_half_extents_m[1]
            {
                top = top.max(h);
            }
        }
    }
    top
}

/// Runs `attempts` grasps with `params` on a heap of `part` built from `seed`. The same
/// seed and parameters give the same result, bit for bit. When the bin empties, a
/// fresh heap (from the same seed) is dropped.
pub fn evaluate(
    part: &Part,
    params: &GraspParams,
    config: &SimConfig,
    attempts: usize,
    seed: u64,
) -> Evaluation {
    let mut heap_rng = Rng::derive(seed, 1);
    let mut camera_rng = Rng::derive(seed, 2);
    let setup = config.setup();
    let mut cell = Cell::heap(part, &config.cell, &mut heap_rng);
    let mut steps = 0;
    let mut out = Vec::with_capacity(attempts);
    for _ in 0..attempts {
        if cell.parts().is_empty() {
            cell = Cell::heap(part, &config.cell, &mut heap_rng);
        }
        let img = capture(&cell, &config.camera, &mut camera_rng);
        let attempt = match plan(&img, params, &setup) {
            Err(why) => {
                cell.shake(&mut heap_rng);
                Attempt {
                    plan: None,
                    outcome: Outcome::NoGrasp(why.to_string()),
                    steps: 0,
                }
            }
            Ok(p) => {
                let done = execute(&mut cell, &p, heap_top(&img, &setup), &config.gripper);
                let settle = cell.settle(240);
                Attempt {
                    plan: Some(p),
                    outcome: done.outcome,
                    steps: done.steps + settle,
                }
            }
        };
        steps += attempt.steps;
        out.push(attempt);
    }
    let successes = out.iter().filter(|a| a.outcome == Outcome::Success).count() as u32;
    Evaluation {
        score: 100.0 * f64::from(successes) / attempts.max(1) as f64,
        successes,
        attempts: out,
        steps,
    }
}
