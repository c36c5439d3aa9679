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

/// One heap under the camera, grasped attempt after attempt: the robot's working
/// state across the attempts of one evaluation. When the bin empties, a fresh heap
/// (from the same seed) is dropped.
pub struct Session<'a> {
    part: &'a Part,
    config: &'a SimConfig,
    setup: Setup,
    heap_rng: Rng,
    camera_rng: Rng,
    cell: Cell,
    /// Physics steps so far, settling included.
    pub steps: usize,
}

impl<'a> Session<'a> {
    /// Drops a heap of `part` built from `seed`.
    pub fn new(part: &'a Part, config: &'a SimConfig, seed: u64) -> Session<'a> {
        let mut heap_rng = Rng::derive(seed, 1);
        let camera_rng = Rng::derive(seed, 2);
        let cell = Cell::heap(part, &config.cell, &mut heap_rng);
        Session {
            part,
            config,
            setup: config.setup(),
            heap_rng,
            camera_rng,
            cell,
            steps: 0,
        }
    }

    /// One attempt: capture, plan with `params`, execute.
    pub fn attempt(&mut self, params: &GraspParams) -> Attempt {
        if self.cell.parts().is_empty() {
            self.cell = Cell::heap(self.part, &self.config.cell, &mut self.heap_rng);
        }
        let img = capture(&self.cell, &self.config.camera, &mut self.camera_rng);
        let attempt = match plan(&img, params, &self.setup) {
            Err(why) => {
                self.cell.shake(&mut self.heap_rng);
                Attempt {
                    plan: None,
                    outcome: Outcome::NoGrasp(why.to_string()),
                    steps: 0,
                }
            }
            Ok(p) => {
                let done = execute(
                    &mut self.cell,
                    &p,
                    heap_top(&img, &self.setup),
                    &self.config.gripper,
                );
                let settle = self.cell.settle(240);
                Attempt {
                    plan: Some(p),
                    outcome: done.outcome,
                    steps: done.steps + settle,
                }
            }
        };
        self.steps += attempt.steps;
        attempt
    }
}

/// The score of a list of attempts.
pub fn summarise(attempts: Vec<Attempt>, steps: usize) -> Evaluation {
    let successes = attempts
        .iter()
        .filter(|a| a.outcome == Outcome::Success)
        .count() as u32;
    Evaluation {
        score: 100.0 * f64::from(successes) / attempts.len().max(1) as f64,
        successes,
        attempts,
        steps,
    }
}

/// Runs `attempts` grasps with `params` on a heap of `part` built from `seed`. The same
/// seed and parameters give the same result, bit for bit.
pub fn evaluate(
    part: &Part,
    params: &GraspParams,
    config: &SimConfig,
    attempts: usize,
    seed: u64,
) -> Evaluation {
    let mut session = Session::new(part, config, seed);
    let out: Vec<Attempt> = (0..attempts).map(|_| session.attempt(params)).collect();
    summarise(out, session.steps)
}
