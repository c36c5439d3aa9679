//! Progress on stderr (hidden when stderr is not a terminal) and the Ctrl-C flag.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use engram_bo::run::Status;
use engram_events::{RunId, RunStarted};
use engram_life::life::Observer;
use engram_life::LifeEvent;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The process-wide stop flag, raised by Ctrl-C or SIGTERM (the handler can only be
/// installed once; `ctrlc`'s `termination` feature makes it catch SIGTERM too).
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        // Failing to install (another handler exists) leaves Ctrl-C at its default.
        let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
        flag
    })
    .clone()
}

/// A progress bar for one run, at `done` trials.
pub fn run_bar(started: &RunStarted, done: u32) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(
        Some(u64::from(started.budget.total())),
        ProgressDrawTarget::stderr(),
    );
    let style = ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(format!("run {} {}", started.run, started.object));
    bar.set_position(u64::from(done));
    bar
}

/// Moves `bar` to where the run stands.
pub fn show(bar: &ProgressBar, status: &Status) {
    bar.set_position(u64::from(status.told));
    bar.set_message(status.to_string());
}

/// An observer of a life of `total_runs` runs: one bar for the life, one per run being
/// driven (several when runs go at once), a line per finished run. Returns the observer
/// and the life's bar.
pub fn life_observer(total_runs: u64) -> (Observer, ProgressBar) {
    let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
    let overall = multi.add(ProgressBar::new(total_runs));
    overall.set_style(
        ProgressStyle::with_template("life [{bar:30}] {pos}/{len} runs ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let bars: Mutex<BTreeMap<RunId, ProgressBar>> = Mutex::new(BTreeMap::new());
    let life = overall.clone();
    let observer: Observer = Arc::new(move |event| {
        let mut bars = bars.lock().unwrap_or_else(|p| p.into_inner());
        match event {
            LifeEvent::Skipped => life.inc(1),
            LifeEvent::RunBegins { started, told } => {
                let bar = multi.add(run_bar(&started, told));
                bars.insert(started.run, bar);
            }
            LifeEvent::Trial { run, status } => {
                if let Some(bar) = bars.get(&run) {
                    show(bar, &status);
                }
            }
            LifeEvent::RunEnds(row) => {
                if let Some(bar) = bars.remove(&row.run) {
                    bar.finish_and_clear();
                    multi.remove(&bar);
                }
                let line = crate::cmd::life::describe_end(&row);
                multi.suspend(|| eprintln!("{line}"));
                life.inc(1);
            }
        }
    });
    (observer, overall)
}
