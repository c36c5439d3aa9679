//! An external black box: a child process speaking JSON lines on stdin/stdout.
//!
//! Engram writes `{"trial": N, "params": [v1, …]}` (physical values) and reads one line
//! back: `{"score": S}` (optionally with `"attempts"` and `"successes"`) or
//! `{"error": "…"}`; a reply may echo `"trial": N`, and one that echoes another trial's
//! number is discarded (so is every line written between trials: a reply can never be
//! recorded for another trial). Garbage, a non-finite score, a line over
//! [`LINE_BYTES_MAX`], silence past the timeout or a dying child is a failed trial; the
//! child's process group is then ended and a fresh child serves the next trial. At the
//! end its input is closed and it has [`EXIT_GRACE`] to exit by itself.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant};

use engram_events::Evaluation;
use serde_json::Value;

/// Longest reply line accepted from a black box, in bytes: a longer one fails the trial
/// (and stops the reading) instead of growing without bound.
pub const LINE_BYTES_MAX: usize = 64 * 1024;
/// Most reply lines buffered between the black box and Engram; past it the reader stops
/// taking its output until Engram reads (the child blocks on a full pipe).
pub const LINES_BUFFERED_MAX: usize = 64;
/// How long a black box may take to exit by itself once its input is closed, before
/// its process group is ended.
pub const EXIT_GRACE: Duration = Duration::from_secs(2);
/// How often a wait for an answer checks whether the child is still alive.
const ALIVE_POLL: Duration = Duration::from_millis(50);

/// A running evaluator process.
pub struct BlackBox {
    argv: Vec<String>,
    timeout: Duration,
    child: Option<Running>,
}

struct Running {
    child: Child,
    /// `None` once closed (the polite way to tell it to finish).
    stdin: Option<ChildStdin>,
    lines: Receiver<Result<String, String>>,
}

/// Signals the whole process group of `child` (it leads its own group), so that its
/// own children end with it. A group that is already gone is not an error.
fn signal_group(child: &Child, signal: libc::c_int) {
    if let Ok(pid) = libc::pid_t::try_from(child.id()) {
        // SAFETY: killpg only sends a signal; a stale group id fails with ESRCH.
        unsafe {
            libc::killpg(pid, signal);
        }
    }
}

fn wait_until(child: &mut Child, deadline: Instant) -> bool {
    loop {
        if matches!(child.try_wait(), Ok(Some(_))) {
            return true;
        }
        if Instant::now() >= deadline {
            return false;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

impl Running {
    /// Ends the child at once with its whole process group (after a failed trial).
    fn kill(mut self) {
        signal_group(&self.child, libc::SIGKILL);
        let _ = self.child.wait();
        self.stdin = None;
    }
}

impl Drop for Running {
    /// The end of a run: close its input, give it [`EXIT_GRACE`] to finish on its own (a
    /// robot driver parks the arm and closes its connection), then end its group.
    fn drop(&mut self) {
        self.stdin = None;
        if !wait_until(&mut self.child, Instant::now() + EXIT_GRACE) {
            signal_group(&self.child, libc::SIGTERM);
            if !wait_until(&mut self.child, Instant::now() + Duration::from_millis(500)) {
                signal_group(&self.child, libc::SIGKILL);
            }
        }
        // Whatever it left behind in its group goes too.
        signal_group(&self.child, libc::SIGKILL);
        let _ = self.child.wait();
    }
}

/// Reads `stdout` line by line into `tx`: each line at most [`LINE_BYTES_MAX`] bytes,
/// at most [`LINES_BUFFERED_MAX`] waiting. Stops at the end, at an error, or at a line
/// that is too long (sent as an error).
fn read_lines(stdout: impl Read, tx: mpsc::SyncSender<Result<String, String>>) {
    let mut reader = BufReader::new(stdout);
    loop {
        let mut line = Vec::new();
        let read = (&mut reader)
            .take(LINE_BYTES_MAX as u64 + 1)
            .read_until(b'\n', &mut line);
        let item = match read {
            Ok(0) => return,
            Ok(_) if line.len() > LINE_BYTES_MAX && !line.ends_with(b"\n") => Err(format!(
                "the evaluator wrote a line longer than {LINE_BYTES_MAX} bytes"
            )),
            Ok(_) => match String::from_utf8(line) {
                Ok(text) => Ok(text.trim_end_matches(['\n', '\r']).to_string()),
                Err(_) => Err("the evaluator wrote a line that is not UTF-8".to_string()),
            },
            Err(e) => Err(format!("reading the evaluator's output: {e}")),
        };
        let stop = item.is_err();
        if tx.send(item).is_err() || stop {
            return;
        }
    }
}

/// A command line that cannot be run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CommandError {
    /// Quotes do not balance.
    #[error("cannot parse evaluator command {0:?} (unbalanced quotes?)")]
    Unparsable(String),
    /// Nothing to run.
    #[error("the evaluator command is empty")]
    Empty,
}

/// Splits a command line as a POSIX shell would (quotes, escapes), without a shell.
pub fn split_command(command: &str) -> Result<Vec<String>, CommandError> {
    let argv = shlex::split(command).ok_or_else(|| CommandError::Unparsable(command.into()))?;
    if argv.is_empty() {
        return Err(CommandError::Empty);
    }
    Ok(argv)
}

impl BlackBox {
    /// An evaluator started on first use from `argv`, answering within `timeout`.
    pub fn new(argv: Vec<String>, timeout: Duration) -> BlackBox {
        BlackBox {
            argv,
            timeout,
            child: None,
        }
    }

    fn start(&self) -> Result<Running, String> {
        let program = self.argv.first().ok_or("the evaluator command is empty")?;
        let mut command = Command::new(program);
        command
            .args(&self.argv[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        {
            // Its own process group: a Ctrl-C meant for engram does not kill the trial,
            // and ending the group ends whatever the child started.
            use std::os::unix::process::CommandExt;
            command.process_group(0);
        }
        let mut child = command
            .spawn()
            .map_err(|e| format!("cannot start evaluator {program:?}: {e}"))?;
        let stdin = child.stdin.take().ok_or("evaluator has no stdin")?;
        let stdout = child.stdout.take().ok_or("evaluator has no stdout")?;
        let (tx, lines) = mpsc::sync_channel(LINES_BUFFERED_MAX);
        std::thread::spawn(move || read_lines(stdout, tx));
        Ok(Running {
            child,
            stdin: Some(stdin),
            lines,
        })
    }

    /// Evaluates one parameter vector; never panics, never hangs past the timeout.
    pub fn evaluate(&mut self, trial: u32, params: &[f64]) -> Evaluation {
        let reply = self.exchange(trial, params);
        if matches!(reply, Evaluation::Failed(_)) {
            // A fresh child serves the next trial; nothing of this one's output survives.
            if let Some(running) = self.child.take() {
                running.kill();
            }
        }
        reply
    }

    fn exchange(&mut self, trial: u32, params: &[f64]) -> Evaluation {
        // A child that finished by itself after its last answer is replaced quietly
        // (one that answers a trial and exits must not fail every other trial).
        if let Some(running) = self.child.as_mut() {
            if matches!(running.child.try_wait(), Ok(Some(_))) {
                if let Some(done) = self.child.take() {
                    done.kill();
                }
            }
        }
        if self.child.is_none() {
            match self.start() {
                Ok(c) => self.child = Some(c),
                Err(e) => return Evaluation::Failed(e),
            }
        }
        let Some(running) = self.child.as_mut() else {
            return Evaluation::Failed("evaluator not running".into());
        };
        // Lines written since the last answer belong to no trial: drop them, say so.
        loop {
            match running.lines.try_recv() {
                Ok(Ok(line)) => tracing::warn!(
                    trial,
                    "discarding a line the evaluator wrote between trials: {}",
                    short(&line)
                ),
                Ok(Err(why)) => return Evaluation::Failed(why),
                Err(TryRecvError::Empty | TryRecvError::Disconnected) => break,
            }
        }
        let request = serde_json::json!({ "trial": trial, "params": params });
        let Some(stdin) = running.stdin.as_mut() else {
            return Evaluation::Failed("the evaluator's input is closed".into());
        };
        if let Err(e) = writeln!(stdin, "{request}").and_then(|()| stdin.flush()) {
            return Evaluation::Failed(format!("evaluator stopped reading its input: {e}"));
        }
        let deadline = Instant::now() + self.timeout;
        let mut exited_at: Option<Instant> = None;
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Evaluation::Failed(format!("no answer within {:?}", self.timeout));
            }
            match running.lines.recv_timeout((deadline - now).min(ALIVE_POLL)) {
                Ok(Ok(line)) => match reply_for(&line, trial) {
                    Some(evaluation) => return evaluation,
                    None => tracing::warn!(
                        trial,
                        "discarding a reply for another trial: {}",
                        short(&line)
                    ),
                },
                Ok(Err(why)) => return Evaluation::Failed(why),
                Err(RecvTimeoutError::Timeout) => {
                    // A child that exited while something it started still holds its
                    // output open would otherwise keep us waiting the whole timeout.
                    if let Ok(Some(status)) = running.child.try_wait() {
                        let since = *exited_at.get_or_insert(Instant::now());
                        if since.elapsed() >= ALIVE_POLL * 2 {
                            return Evaluation::Failed(format!(
                                "evaluator exited without answering ({status})"
                            ));
                        }
                    }
                }
                Err(RecvTimeoutError::Disconnected) => {
                    let status = running
                        .child
                        .wait()
                        .map(|s| s.to_string())
                        .unwrap_or_else(|e| e.to_string());
                    return Evaluation::Failed(format!(
                        "evaluator exited without answering ({status})"
                    ));
                }
            }
        }
    }
}

/// The evaluation a reply line gives for `trial`, or `None` when the line echoes
/// another trial's number (a stale reply: it must never be recorded for this one).
fn reply_for(line: &str, trial: u32) -> Option<Evaluation> {
    let echoed = serde_json::from_str::<Value>(line.trim())
        .ok()
        .and_then(|v| v.get("trial").map(|t| t.as_u64()));
    match echoed {
        Some(Some(t)) if t != u64::from(trial) => None,
        Some(None) => Some(Evaluation::Failed(format!(
            "the reply's \"trial\" is not a trial number: {}",
            short(line)
        ))),
        _ => Some(parse_reply(line)),
    }
}

fn short(line: &str) -> String {
    let mut s: String = line.chars().take(120).collect();
    if s.len() < line.len() {
        s.push('…');
    }
    s
}

/// Parses one reply line of the protocol.
pub fn parse_reply(line: &str) -> Evaluation {
    let value: Value = match serde_json::from_str(line.trim()) {
        Ok(v) => v,
        Err(_) if line.contains("NaN") || line.contains("Infinity") => {
            return Evaluation::Failed(format!("score is not a finite number: {}", short(line)))
        }
        Err(e) => return Evaluation::Failed(format!("not a JSON reply ({e}): {}", short(line))),
    };
    if let Some(error) = value.get("error") {
        let message = error
            .as_str()
            .map_or_else(|| error.to_string(), str::to_string);
        return Evaluation::Failed(format!("evaluator error: {}", short(&message)));
    }
    let Some(score) = value.get("score").and_then(Value::as_f64) else {
        return Evaluation::Failed(format!("reply has no numeric \"score\": {}", short(line)));
    };
    if !score.is_finite() {
        return Evaluation::Failed(format!("score {score} is not finite"));
    }
    let count = |key: &str| {
        value
            .get(key)
            .and_then(Value::as_u64)
            .and_then(|v| u32::try_from(v).ok())
    };
    let (attempts, successes) = match (count("attempts"), count("successes")) {
        (Some(a), Some(s)) if s <= a => (a, s),
        (None, None) => (0, 0),
        _ => {
            return Evaluation::Failed(format!("inconsistent attempts/successes: {}", short(line)))
        }
    };
    Evaluation::Score {
        score,
        attempts,
        successes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_are_parsed_or_named() {
        assert_eq!(
            parse_reply(r#"{"score": 60.0, "attempts": 15, "successes": 9}"#),
            Evaluation::Score {
                score: 60.0,
                attempts: 15,
                successes: 9
            }
        );
        assert_eq!(
            parse_reply(r#"{"score": 1}"#),
            Evaluation::Score {
                score: 1.0,
                attempts: 0,
                successes: 0
            }
        );
        let failed = |line: &str| match parse_reply(line) {
            Evaluation::Failed(why) => why,
            other => panic!("{line} gave {other:?}"),
        };
        assert!(failed(r#"{"error": "gripper jammed"}"#).contains("gripper jammed"));
        assert!(failed(r#"{"score": NaN}"#).contains("not a finite number"));
        assert!(failed("hello").contains("not a JSON reply"));
        assert!(failed(r#"{"value": 3}"#).contains("no numeric"));
        assert!(failed(r#"{"score": 3, "attempts": 2, "successes": 5}"#).contains("inconsistent"));
    }
}
