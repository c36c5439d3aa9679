//! The robot actor: turns "grasp with these parameters, K times" into outcomes.
//!
//! Three backends behind one message ([`Grasp`]): the simulated bin-picking cell
//! ([`Backend::Sim`], one tracing span per attempt), an external process
//! ([`Backend::External`]) speaking the JSON-lines protocol of `engram optimize`, so a
//! real robot or another simulator can take the cell's place, and a function
//! ([`Backend::Function`], synthetic black boxes for demos and tests). The robot is a
//! `SyncActor`: physics never blocks an arbiter, and [`start`] runs as many robots as
//! trials may be out at once, each with its own backend (its own child process).
#![deny(missing_docs)]

pub mod external;

use std::sync::Arc;
use std::time::{Duration, Instant};

use actix::prelude::*;
use engram_sim::eval::{summarise, Session, SimConfig};
use engram_sim::gripper::Outcome;
use engram_sim::pipeline::GraspParams;

pub use engram_events::Evaluation;
pub use external::{split_command, BlackBox, CommandError};

/// A synthetic black box: one evaluation of one grasp job.
pub type GraspFn = Arc<dyn Fn(&Grasp) -> Evaluation + Send + Sync>;

/// Where grasps are carried out.
#[derive(Clone)]
pub enum Backend {
    /// The simulated cell.
    Sim(SimConfig),
    /// A child process (JSON lines on stdin/stdout), restarted after a failure.
    External {
        /// The command and its arguments.
        argv: Vec<String>,
        /// How long one evaluation may take.
        timeout: Duration,
    },
    /// A function of the grasp job (deterministic given its seed).
    Function(GraspFn),
}

impl std::fmt::Debug for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Backend::Sim(c) => f.debug_tuple("Sim").field(c).finish(),
            Backend::External { argv, timeout } => f
                .debug_struct("External")
                .field("argv", argv)
                .field("timeout", timeout)
                .finish(),
            Backend::Function(_) => f.write_str("Function(..)"),
        }
    }
}

enum Worker {
    Sim(SimConfig),
    External(BlackBox),
    Function(GraspFn),
}

/// The robot actor.
pub struct RobotActor {
    worker: Worker,
    /// Held while this robot (and its backend: a child process) lives.
    _alive: Arc<()>,
}

impl RobotActor {
    /// A robot using `backend`; it holds `alive` until it is gone.
    pub fn new(backend: &Backend, alive: Arc<()>) -> RobotActor {
        let worker = match backend {
            Backend::Sim(c) => Worker::Sim(c.clone()),
            Backend::External { argv, timeout } => {
                Worker::External(BlackBox::new(argv.clone(), *timeout))
            }
            Backend::Function(f) => Worker::Function(f.clone()),
        };
        RobotActor {
            worker,
            _alive: alive,
        }
    }
}

impl Actor for RobotActor {
    type Context = SyncContext<Self>;
}

/// Grasp `object` `attempts` times with one parameter set.
#[derive(Debug, Clone, Message)]
#[rtype(result = "Grasped")]
pub struct Grasp {
    /// The object in the bin (a catalogue part for the sim backend).
    pub object: String,
    /// The run (for tracing).
    pub run: u64,
    /// The run's iteration (the external protocol's trial number).
    pub trial: u32,
    /// The parameters, scaled to [0, 1].
    pub unit_params: Vec<f64>,
    /// The parameters in physical units (what an external process is sent).
    pub params: Vec<f64>,
    /// Grasp attempts.
    pub attempts: u32,
    /// Seed of the heap and camera.
    pub seed: u64,
}

/// What the robot did.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasped {
    /// The score, or why there is none.
    pub evaluation: Evaluation,
    /// The robot's own working time.
    pub robot_time: Duration,
}

fn sim_grasp(config: &SimConfig, g: &Grasp) -> Evaluation {
    let Some(part) = engram_sim::parts::part(&g.object) else {
        return Evaluation::Failed(format!(
            "the simulated cell has no part {:?} (see `engram sim parts`)",
            g.object
        ));
    };
    let params = match GraspParams::from_unit(&g.unit_params) {
        Ok(p) => p,
        Err(e) => return Evaluation::Failed(e.to_string()),
    };
    let mut session = Session::new(part, config, g.seed);
    let mut attempts = Vec::with_capacity(g.attempts as usize);
    for k in 0..g.attempts {
        let span = tracing::debug_span!("attempt", k);
        let _enter = span.enter();
        let a = session.attempt(&params);
        match &a.outcome {
            Outcome::NoGrasp(why) => tracing::debug!(why = why.as_str(), "no grasp"),
            other => tracing::debug!(outcome = other.name(), steps = a.steps, "grasped"),
        }
        attempts.push(a);
    }
    let e = summarise(attempts, session.steps);
    Evaluation::Score {
        score: e.score,
        attempts: e.attempts.len() as u32,
        successes: e.successes,
    }
}

impl Handler<Grasp> for RobotActor {
    type Result = MessageResult<Grasp>;

    fn handle(&mut self, g: Grasp, _ctx: &mut Self::Context) -> Self::Result {
        let span = tracing::info_span!(
            "trial",
            run = g.run,
            iteration = g.trial,
            object = g.object.as_str()
        );
        let _enter = span.enter();
        let t = Instant::now();
        let evaluation = match &mut self.worker {
            Worker::Sim(config) => sim_grasp(config, &g),
            Worker::External(bb) => bb.evaluate(g.trial, &g.params),
            Worker::Function(f) => f(&g),
        };
        MessageResult(Grasped {
            evaluation,
            robot_time: t.elapsed(),
        })
    }
}

/// Robots started by [`start`]: their address, and a way to wait until every one of
/// them (and its backend's child process) is gone.
pub struct Robots {
    /// Where grasp jobs go (to whichever robot is free).
    pub addr: Addr<RobotActor>,
    alive: Arc<()>,
}

impl Robots {
    /// Drops the address and waits up to `timeout` for every robot to end: an external
    /// backend's child gets its grace period to exit by itself before the process goes.
    /// Must run inside the actix system (whose arbiter hands the robots their end).
    pub async fn stop(self, timeout: Duration) -> bool {
        let Robots { addr, alive } = self;
        drop(addr);
        let deadline = Instant::now() + timeout;
        while Arc::strong_count(&alive) > 1 {
            if Instant::now() >= deadline {
                return false;
            }
            actix::clock::sleep(Duration::from_millis(10)).await;
        }
        true
    }
}

/// How long [`Robots::stop`] should wait: an external child's grace and its group's end.
pub const STOP_TIMEOUT: Duration = Duration::from_secs(4);

/// Starts `robots` robots (at least one), each on a thread of its own with its own
/// backend; a grasp job goes to whichever is free.
pub fn start(backend: Backend, robots: usize) -> Robots {
    let alive = Arc::new(());
    let token = alive.clone();
    let addr = SyncArbiter::start(robots.max(1), move || {
        RobotActor::new(&backend, token.clone())
    });
    Robots { addr, alive }
}
