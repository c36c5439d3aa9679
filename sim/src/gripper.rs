//! A parallel-jaw gripper executing one planned grasp: a kinematic palm carrying two
//! dynamic fingers on force-limited prismatic motors; guarded descent, close, lift, hold.

use rapier3d::prelude::*;

use crate::cell::{Cell, PartHandle};
use crate::pipeline::GraspPlan;

/// The gripper's geometry, motors and motion. Built once, then immutable.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperConfig {
    /// Widest distance between the pads, m.
    pub opening_max_m: f32,
    /// Pad thickness along the closing axis, m.
    pub finger_thickness_m: f32,
    /// Pad width across the closing axis, m.
    pub finger_width_m: f32,
    /// Finger length, m.
    pub finger_length_m: f32,
    /// Most force each finger motor exerts, N.
    pub grip_force_n: f32,
    /// Friction of the pads.
    pub pad_friction: f32,
    /// Descent and lift speed, m/s.
    pub speed_m_s: f32,
    /// Lift above the bin walls before the hold, m.
    pub lift_m: f32,
    /// Closing time, s.
    pub close_s: f32,
    /// Hold time after the lift, s.
    pub hold_s: f32,
    /// Contact impulse on a finger during descent that stops it (guarded move), N·s.
    pub guard_impulse_n_s: f32,
}

impl Default for GripperConfig {
    fn default() -> Self {
        GripperConfig {
            opening_max_m: 0.10,
            finger_thickness_m: 0.01,
            finger_width_m: 0.02,
            finger_length_m: 0.06,
            grip_force_n: 25.0,
            pad_friction: 1.0,
            speed_m_s: 0.25,
            lift_m: 0.06,
            close_s: 0.25,
            hold_s: 0.3,
            guard_impulse_n_s: 0.2,
        }
    }
}

/// How one attempt ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Exactly one part lifted and still between the fingers after the hold.
    Success,
    /// The pipeline proposed no grasp.
    NoGrasp(String),
    /// The fingers hit something on the way down and nothing was lifted.
    CollisionOnDescent,
    /// The fingers closed on nothing.
    Missed,
    /// Something was held at first but nothing was lifted or it fell during the hold.
    Slipped,
    /// More than one part was lifted.
    DoublePick(usize),
}

impl Outcome {
    /// A short snake_case name of the outcome.
    pub fn name(&self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::NoGrasp(_) => "no_grasp",
            Outcome::CollisionOnDescent => "collision_on_descent",
            Outcome::Missed => "missed",
            Outcome::Slipped => "slipped",
            Outcome::DoublePick(_) => "double_pick",
        }
    }
}

struct Gripper {
    palm: RigidBodyHandle,
    fingers: [RigidBodyHandle; 2],
    finger_colliders: [ColliderHandle; 2],
    joints: [ImpulseJointHandle; 2],
}

const PALM_HALF_HEIGHT: f32 = 0.01;

fn palm_pose(plan: &GraspPlan, tip_z: f32, g: &GripperConfig) -> Pose {
    let z = tip_z + g.finger_length_m + PALM_HALF_HEIGHT;
    Pose::from_parts(
        Vector::new(plan.centre[0], plan.centre[1], z),
        Rotation::from_rotation_z(plan.yaw),
    )
}

fn build(cell: &mut Cell, plan: &GraspPlan, tip_z: f32, g: &GripperConfig) -> Gripper {
    let world = &mut cell.world;
    let pose = palm_pose(plan, tip_z, g);
    let palm = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(pose));
    world.insert_collider(
        ColliderBuilder::cuboid(
            0.5 * g.opening_max_m + g.finger_thickness_m,
            0.5 * g.finger_width_m,
            PALM_HALF_HEIGHT,
        ),
        Some(palm),
    );
    let half = 0.5 * plan.opening + 0.5 * g.finger_thickness_m;
    let mut fingers = [palm; 2];
    let mut colliders = [ColliderHandle::invalid(); 2];
    let mut joints = [ImpulseJointHandle::invalid(); 2];
    for (k, sign) in [1.0f32, -1.0].into_iter().enumerate() {
        let local = Vector::new(
            sign * half,
            0.0,
            -PALM_HALF_HEIGHT - 0.5 * g.finger_length_m,
        );
        let finger_pose = Pose::from_parts(pose.transform_point(local), pose.rotation);
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(finger_pose)
                .ccd_enabled(true),
        );
        colliders[k] = world.insert_collider(
            ColliderBuilder::cuboid(
                0.5 * g.finger_thickness_m,
                0.5 * g.finger_width_m,
                0.5 * g.finger_length_m,
            )
            .density(2_000.0)
            .friction(g.pad_friction),
            Some(body),
        );
        let joint = PrismaticJointBuilder::new(Vector::new(sign, 0.0, 0.0))
            .local_anchor1(Vector::new(0.0, 0.0, -PALM_HALF_HEIGHT))
            .local_anchor2(Vector::new(0.0, 0.0, 0.5 * g.finger_length_m))
            .limits([
                0.5 * g.finger_thickness_m,
                0.5 * g.opening_max_m + g.finger_thickness_m,
            ])
            .motor_position(half, 2.0e4, 2.0e2)
            .motor_max_force(g.grip_force_n)
            .contacts_enabled(false);
        joints[k] = world.insert_impulse_joint(palm, body, joint);
        fingers[k] = body;
    }
    Gripper {
        palm,
        fingers,
        finger_colliders: colliders,
        joints,
    }
}

fn set_finger_targets(cell: &mut Cell, gr: &Gripper, target: f32, g: &GripperConfig) {
    for j in gr.joints {
        if let Some(joint) = cell.world.impulse_joints.get_mut(j, true) {
            if let Some(p) = joint.data.as_prismatic_mut() {
                p.set_motor_position(target, 2.0e4, 2.0e2);
                p.set_motor_max_force(g.grip_force_n);
            }
        }
    }
}

fn finger_impulse(cell: &Cell, gr: &Gripper) -> f32 {
    gr.finger_colliders
        .iter()
        .map(|c| {
            cell.world
                .contact_pairs_with(*c)
                .map(|p| p.total_impulse_magnitude())
                .sum::<f32>()
        })
        .sum()
}

fn pad_gap(cell: &Cell, gr: &Gripper, g: &GripperConfig) -> f32 {
    let a = cell.world.bodies[gr.fingers[0]].translation();
    let b = cell.world.bodies[gr.fingers[1]].translation();
    (a - b).length() - g.finger_thickness_m
}

/// Physics steps an attempt took, and how it ended.
pub struct Executed {
    /// The outcome.
    pub outcome: Outcome,
    /// Physics steps simulated.
    pub steps: usize,
}

/// Executes `plan` in the cell; the picked part(s) leave the cell, the heap is
/// disturbed as physics says.
pub fn execute(cell: &mut Cell, plan: &GraspPlan, heap_top: f32, g: &GripperConfig) -> Executed {
    let dt = cell.config().dt_s;
    let start_tip = heap_top.max(plan.region_top) + 0.02;
    let gr = build(cell, plan, start_tip, g);
    let mut steps = 0;
    let mut step = |cell: &mut Cell| {
        cell.world.step();
        steps += 1;
    };
    // Guarded descent.
    let mut tip = start_tip;
    let mut collided = false;
    while tip > plan.tip_z {
        tip = (tip - g.speed_m_s * dt).max(plan.tip_z);
        let pose = palm_pose(plan, tip, g);
        if let Some(b) = cell.world.bodies.get_mut(gr.palm) {
            b.set_next_kinematic_position(pose);
        }
        step(cell);
        if finger_impulse(cell, &gr) > g.guard_impulse_n_s {
            collided = true;
            break;
        }
    }
    // Close.
    set_finger_targets(cell, &gr, 0.5 * g.finger_thickness_m - 0.01, g);
    for _ in 0..(g.close_s / dt).ceil() as usize {
        step(cell);
    }
    let closed_on_nothing = pad_gap(cell, &gr, g) < 0.002;
    // Lift.
    let lift_to = cell.config().wall_height_m + g.lift_m + g.finger_length_m;
    while tip < lift_to {
        tip = (tip + g.speed_m_s * dt).min(lift_to);
        let pose = palm_pose(plan, tip, g);
        if let Some(b) = cell.world.bodies.get_mut(gr.palm) {
            b.set_next_kinematic_position(pose);
        }
        step(cell);
    }
    for _ in 0..(g.hold_s / dt).ceil() as usize {
        step(cell);
    }
    // Judge: parts above the walls and between the pads.
    let wall_top = cell.config().wall_height_m;
    let palm_xy = {
        let t = cell.world.bodies[gr.palm].translation();
        Vector::new(t.x, t.y, 0.0)
    };
    let lifted: Vec<PartHandle> = cell
        .parts()
        .iter()
        .copied()
        .filter(|p| {
            let v = cell.part_position(*p);
            v.z > wall_top + 0.01
                && (Vector::new(v.x, v.y, 0.0) - palm_xy).length() < 0.5 * g.opening_max_m
        })
        .collect();
    let outcome = match lifted.len() {
        1 => Outcome::Success,
        0 if closed_on_nothing && !collided => Outcome::Missed,
        0 if collided => Outcome::CollisionOnDescent,
        0 => Outcome::Slipped,
        n => Outcome::DoublePick(n),
    };
    for p in &lifted {
        cell.remove_part(*p);
    }
    cell.world.remove_body_with_colliders(gr.palm, true);
    for f in gr.fingers {
        cell.world.remove_body_with_colliders(f, true);
    }
    cell.remove_escaped();
    Executed { outcome, steps }
}
