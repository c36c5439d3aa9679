//! The cell: a bin, a heap of identical parts dropped into it, settled by physics.

use engram_rng::Rng;
use rapier3d::prelude::*;

use crate::parts::Part;

/// Geometry and physics settings of the cell. Built once, then immutable.
#[derive(Debug, Clone, PartialEq)]
pub struct CellConfig {
    /// Parts dropped into the bin.
    pub parts_count: usize,
    /// Inner half-extents of the bin floor (x, y), m.
    pub bin_half_extents_m: [f32; 2],
    /// Height of the bin walls above the floor, m.
    pub wall_height_m: f32,
    /// Physics timestep, s.
    pub dt_s: f32,
    /// Most steps a settle may take.
    pub settle_steps_max: usize,
    /// Friction coefficient of every surface.
    pub friction: f32,
    /// Density of the parts, kg/m³ (aluminium-like).
    pub density_kg_m3: f32,
}

impl Default for CellConfig {
    fn default() -> Self {
        CellConfig {
            parts_count: 12,
            bin_half_extents_m: [0.12, 0.09],
            wall_height_m: 0.08,
            dt_s: 1.0 / 240.0,
            settle_steps_max: 1_200,
            friction: 0.7,
            density_kg_m3: 2_700.0,
        }
    }
}

/// Handle of one part in the heap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PartHandle(pub RigidBodyHandle);

/// The simulated cell. The caller owns it and drives it step by step.
pub struct Cell {
    /// The physics world (bin, parts, and the gripper during an attempt).
    pub world: PhysicsWorld,
    pub(crate) parts: Vec<PartHandle>,
    pub(crate) config: CellConfig,
    pub(crate) part_shape: SharedShape,
}

fn random_rotation(rng: &mut Rng) -> Rotation {
    // Uniform random unit quaternion (Shoemake).
    let (u1, u2, u3) = (
        rng.uniform() as f32,
        rng.uniform() as f32,
        rng.uniform() as f32,
    );
    let tau = std::f32::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    Rotation::from_xyzw(
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    )
    .normalize()
}

impl Cell {
    /// A settled heap of `config.parts_count` copies of `part`, dropped at seeded
    /// random poses in layers above the bin.
    pub fn heap(part: &Part, config: &CellConfig, rng: &mut Rng) -> Cell {
        let mut world = PhysicsWorld::new();
        world.integration_parameters.dt = config.dt_s;
        // z is up in the cell (rapier defaults to y-up).
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        let [hx, hy] = config.bin_half_extents_m;
        let (h, t) = (config.wall_height_m, 0.01);
        let bin = world.insert_body(RigidBodyBuilder::fixed());
        for (centre, half) in [
            ([0.0, 0.0, -t], [hx + 2.0 * t, hy + 2.0 * t, t]),
            ([hx + t, 0.0, h / 2.0], [t, hy + 2.0 * t, h / 2.0]),
            ([-hx - t, 0.0, h / 2.0], [t, hy + 2.0 * t, h / 2.0]),
            ([0.0, hy + t, h / 2.0], [hx, t, h / 2.0]),
            ([0.0, -hy - t, h / 2.0], [hx, t, h / 2.0]),
        ] {
            world.insert_collider(
                ColliderBuilder::cuboid(half[0], half[1], half[2])
                    .translation(Vector::new(centre[0], centre[1], centre[2]))
                    .friction(config.friction),
                Some(bin),
            );
        }
        let shapes: Vec<(Pose, SharedShape)> = part
            .hulls
            .iter()
            .filter_map(|hull| {
                let pts: Vec<Vector> = hull.iter().map(|p| Vector::new(p[0], p[1], p[2])).collect();
                SharedShape::convex_hull(&pts).map(|s| (Pose::identity(), s))
            })
            .collect();
        let part_shape = SharedShape::compound(shapes);
        let (lo, hi) = part.mesh.bounds();
        let diameter = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f32>().sqrt();
        let (cols, rows) = (3usize, 2usize);
        let mut parts = Vec::with_capacity(config.parts_count);
        for i in 0..config.parts_count {
            let layer = i / (cols * rows);
            let cell = i % (cols * rows);
            let (cx, cy) = (cell % cols, cell / cols);
            let jitter = |rng: &mut Rng| (rng.uniform() as f32 - 0.5) * 0.01;
            let x = -hx + (cx as f32 + 0.5) * 2.0 * hx / cols as f32 + jitter(rng);
            let y = -hy + (cy as f32 + 0.5) * 2.0 * hy / rows as f32 + jitter(rng);
            let z = 0.5 * diameter + 0.01 + layer as f32 * (diameter + 0.01);
            let pose = Pose::from_parts(Vector::new(x, y, z), random_rotation(rng));
            let body = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(pose)
                    .linear_damping(0.3)
                    .angular_damping(0.8),
            );
            world.insert_collider(
                ColliderBuilder::new(part_shape.clone())
                    .density(config.density_kg_m3)
                    .friction(config.friction),
                Some(body),
            );
            parts.push(PartHandle(body));
        }
        let mut cell = Cell {
            world,
            parts,
            config: config.clone(),
            part_shape,
        };
        cell.settle(config.settle_steps_max);
        cell.remove_escaped();
        cell
    }

    /// The parts still in the cell.
    pub fn parts(&self) -> &[PartHandle] {
        &self.parts
    }

    /// The configuration.
    pub fn config(&self) -> &CellConfig {
        &self.config
    }

    /// The collision shape of one part.
    pub fn part_shape(&self) -> &SharedShape {
        &self.part_shape
    }

    /// Whether every part is (nearly) at rest.
    pub fn at_rest(&self) -> bool {
        self.parts.iter().all(|p| {
            let b = &self.world.bodies[p.0];
            b.is_sleeping() || (b.linvel().length() < 0.005 && b.angvel().length() < 0.05)
        })
    }

    /// Steps until the heap is at rest (checked every 10 steps) or `steps_max`;
    /// returns the steps taken.
    pub fn settle(&mut self, steps_max: usize) -> usize {
        let mut steps = 0;
        while steps < steps_max {
            for _ in 0..10 {
                self.world.step();
            }
            steps += 10;
            if steps >= 30 && self.at_rest() {
                break;
            }
        }
        steps
    }

    /// Stirs the heap (as a robot does when it sees nothing to grasp): every part gets a
    /// small random kick, then the heap settles again.
    pub fn shake(&mut self, rng: &mut Rng) {
        for p in self.parts.clone() {
            if let Some(b) = self.world.bodies.get_mut(p.0) {
                let kick = |rng: &mut Rng| (rng.uniform() as f32 - 0.5) * 0.6;
                b.set_linvel(
                    Vector::new(kick(rng), kick(rng), 0.4 + 0.3 * rng.uniform() as f32),
                    true,
                );
            }
        }
        self.settle(self.config.settle_steps_max / 2);
        self.remove_escaped();
    }

    /// Position of a part's origin.
    pub fn part_position(&self, p: PartHandle) -> Vector {
        self.world.bodies[p.0].translation()
    }

    /// Whether a point is inside the bin's walls (x, y) and below their top (z).
    pub fn inside_bin(&self, v: Vector) -> bool {
        let [hx, hy] = self.config.bin_half_extents_m;
        v.x.abs() <= hx && v.y.abs() <= hy && v.z <= self.config.wall_height_m + 0.02
    }

    /// Removes a part from the cell (it was picked, or it left the bin).
    pub fn remove_part(&mut self, p: PartHandle) {
        self.world.remove_body_with_colliders(p.0, true);
        self.parts.retain(|q| *q != p);
    }

    /// Removes parts that bounced out of the bin.
    pub fn remove_escaped(&mut self) {
        let escaped: Vec<PartHandle> = self
            .parts
            .iter()
            .copied()
            .filter(|p| !self.inside_bin(self.part_position(*p)))
            .collect();
        for p in escaped {
            self.remove_part(p);
        }
    }
}
