//! An external black box: a child process speaking JSON lines on stdin/stdout.
//!
//! Engram writes `{"trial": N, "params": [v1, …]}` (physical values) and reads one line
//! back: `{"score": S}` (optionally with `"attempts"` and `"successes"`) or
//! `{"error": "…"}`. Garbage, a non-finite score, silence past the timeout or a dying
//! child is a failed trial; the child is then restarted for the next one.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::Duration;

use engram_events::Evaluation;
use serde_json::Value;

/// A running evaluator process.
pub struct BlackBox {
    argv: Vec<String>,
    timeout: Duration,
    child: Option<Running>,
}

struct Running {
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<std::io::Result<String>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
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
        let mut command = Command::new(&self.argv[0]);
        command
            .args(&self.argv[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        #[cfg(unix)]
        {
            // Its own process group: a Ctrl-C meant for engram does not kill the trial.
            use std::os::unix::process::CommandExt;
            command.process_group(0);
        }
        let mut child = command
            .spawn()
            .map_err(|e| format!("cannot start evaluator {:?}: {e}", self.argv[0]))?;
        let stdin = child.stdin.take().ok_or("evaluator has no stdin")?;
        let stdout = child.stdout.take().ok_or("evaluator has no stdout")?;
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let stop = line.is_err();
                if tx.send(line).is_err() || stop {
                    break;
                }
            }
        });
        Ok(Running {
            child,
            stdin,
            lines,
        })
    }

    /// Evaluates one parameter vector; never panics, never hangs past the timeout.
    pub fn evaluate(&mut self, trial: u32, params: &[f64]) -> Evaluation {
        let reply = self.exchange(trial, params);
        if matches!(reply, Evaluation::Failed(_)) {
            self.child = None; // kill; a fresh child serves the next trial
        }
        reply
    }

    fn exchange(&mut self, trial: u32, params: &[f64]) -> Evaluation {
        if self.child.is_none() {
            match self.start() {
                Ok(c) => self.child = Some(c),
                Err(e) => return Evaluation::Failed(e),
            }
        }
        let Some(running) = self.child.as_mut() else {
            return Evaluation::Failed("evaluator not running".into());
        };
        let request = serde_json::json!({ "trial": trial, "params": params });
        if let Err(e) = writeln!(running.stdin, "{request}").and_then(|()| running.stdin.flush()) {
            return Evaluation::Failed(format!("evaluator stopped reading its input: {e}"));
        }
        match running.lines.recv_timeout(self.timeout) {
            Ok(Ok(line)) => parse_reply(&line),
            Ok(Err(e)) => Evaluation::Failed(format!("reading the evaluator's output: {e}")),
            Err(RecvTimeoutError::Timeout) => {
                Evaluation::Failed(format!("no answer within {:?}", self.timeout))
            }
            Err(RecvTimeoutError::Disconnected) => {
                let status = running
                    .child
                    .wait()
                    .map(|s| s.to_string())
                    .unwrap_or_else(|e| e.to_string());
                Evaluation::Failed(format!("evaluator exited without answering ({status})"))
            }
        }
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
