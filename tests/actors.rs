//! The actors in processes of their own, found through the bus: a remote evaluator
//! serving a life (and restarted after SIGKILL), the similarity actor refusing bad
//! clouds and registering good ones, the Python vision publisher, and a second life on
//! the same data directory.

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::{fresh_domain, ok};
use engram_bus::payload::CloudHeader;
use engram_bus::{Bus, NearestAnswer, Point, Topic};

/// A child `engram` process, killed when dropped.
struct Actor {
    child: Child,
}

impl Drop for Actor {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Actor {
    /// Starts `engram --bus-domain DOMAIN --data DATA ARGS…` and waits (≤ 60 s) for its
    /// "ready" line on stdout.
    fn start(domain: &str, data: &Path, args: &[&str]) -> Actor {
        let mut child = Command::new(env!("CARGO_BIN_EXE_engram"))
            .arg("--bus-domain")
            .arg(domain)
            .arg("--data")
            .arg(data)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("engram starts");
        let stdout = child.stdout.take().expect("stdout");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if line.contains("ready") {
                    let _ = tx.send(());
                }
            }
        });
        rx.recv_timeout(Duration::from_secs(60))
            .unwrap_or_else(|_| panic!("engram {args:?} did not get ready within 60 s"));
        Actor { child }
    }

    fn interrupt(mut self) {
        let pid = self.child.id().to_string();
        let _ = Command::new("kill").args(["-INT", &pid]).status();
        let status = self.child.wait().expect("the actor exits");
        assert!(status.success(), "the actor did not stop cleanly: {status}");
    }

    fn sigkill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn run_in(domain: &str, data: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_engram"))
        .arg("--bus-domain")
        .arg(domain)
        .arg("--data")
        .arg(data)
        .args(args)
        .output()
        .expect("engram runs")
}

fn life_remote(domain: &str, data: &Path, part: &str) -> serde_json::Value {
    let out = run_in(
        domain,
        data,
        &[
            "life",
            "--parts",
            part,
            "--budget",
            "3,1,1",
            "--attempts",
            "2",
            "--evaluator",
            "remote",
            "--trial-timeout",
            "60s",
            "--json",
        ],
    );
    assert!(
        out.status.success(),
        "life with a remote evaluator failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().expect("a summary")).expect("JSON summary")
}

#[test]
fn a_remote_evaluator_serves_a_life_and_a_killed_one_is_replaced() {
    let domain = fresh_domain();
    let dir = tempfile::tempdir().unwrap();
    let evaluator = Actor::start(&domain, dir.path(), &["actor", "evaluator"]);
    let first = life_remote(&domain, dir.path(), "peg");
    assert_eq!(
        first["runs"][0]["final_scores"].as_array().unwrap().len(),
        1
    );
    // The evaluator dies without cleaning up; a new one takes its place on the bus.
    evaluator.sigkill();
    let evaluator = Actor::start(&domain, dir.path(), &["actor", "evaluator"]);
    let second = life_remote(&domain, dir.path(), "hex-nut");
    assert_eq!(second["runs"][0]["part"], "hex-nut");
    assert_eq!(second["runs"][0]["transfer_from"], "peg");
    evaluator.interrupt();
    let episodic: serde_json::Value =
        serde_json::from_str(&ok(dir.path(), &["memory", "episodic", "--json"])).unwrap();
    let runs = episodic.as_array().unwrap();
    assert_eq!(runs.len(), 2);
    for r in runs {
        assert_eq!(r["trials"].as_array().unwrap().len(), 5, "{r}");
    }
}

#[test]
fn without_an_evaluator_trials_fail_with_a_reason_and_the_life_stops() {
    let domain = fresh_domain();
    let dir = tempfile::tempdir().unwrap();
    let out = run_in(
        &domain,
        dir.path(),
        &[
            "life",
            "--parts",
            "peg",
            "--budget",
            "6,1,1",
            "--attempts",
            "1",
            "--evaluator",
            "remote",
            "--trial-timeout",
            "200ms",
        ],
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("5 failed trials in a row"), "{err}");
    let trials = ok(dir.path(), &["memory", "episodic", "--run", "0", "--json"]);
    assert!(trials.contains("no evaluator answered"), "{trials}");
}

fn answer(inbox: &engram_bus::Inbox<NearestAnswer>, frame: u64) -> NearestAnswer {
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        if let Some(a) = inbox.next(Duration::from_millis(200)).expect("inbox") {
            if a.frame == frame {
                return a;
            }
        }
    }
    panic!("no answer to frame {frame}");
}

fn send_until_received(
    publisher: &engram_bus::CloudPublisher,
    header: CloudHeader,
    points: &[[f32; 3]],
) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let n = publisher
            .send_with(points.len(), |slots| {
                for (s, p) in slots.iter_mut().zip(points) {
                    s.write(Point {
                        x: p[0],
                        y: p[1],
                        z: p[2],
                    });
                }
                header
            })
            .expect("send");
        if n > 0 {
            return;
        }
        assert!(Instant::now() < deadline, "nobody subscribes to the clouds");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn part_cloud(dir: &Path, part: &str, partial: bool) -> std::path::PathBuf {
    let file = dir.join(format!(
        "{part}{}.ply",
        if partial { "-partial" } else { "" }
    ));
    let mut args = vec![
        "sim",
        "cloud",
        "--part",
        part,
        "--out",
        file.to_str().unwrap(),
    ];
    if partial {
        args.push("--partial");
    }
    ok(dir, &args);
    file
}

#[test]
fn the_similarity_actor_refuses_bad_clouds_keeps_running_and_registers_good_ones() {
    let domain = fresh_domain();
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let actor = Actor::start(
        &domain,
        &data,
        &["actor", "similarity", "--max-points", "5000"],
    );
    engram_bus::domain::use_domain(&domain).unwrap();
    let bus = Bus::join("test-vision").unwrap();
    let inbox = bus
        .inbox::<NearestAnswer>(Topic::SimilarityNearest)
        .unwrap();
    let publisher = bus.cloud_publisher(8000).unwrap();
    let good = engram_similarity::cloud::read(&part_cloud(dir.path(), "peg-xl", false)).unwrap();

    // A header that lies about the length.
    let mut lying = CloudHeader::new(1, good.len(), "liar");
    lying.points += 7;
    send_until_received(&publisher, lying, &good);
    let a = answer(&inbox, 1);
    assert_eq!(a.status, NearestAnswer::REJECTED);
    assert!(
        a.reason.get().unwrap().contains("declares"),
        "{:?}",
        a.reason
    );
    // A NaN coordinate.
    let mut nan = good.clone();
    nan[11][1] = f32::NAN;
    send_until_received(&publisher, CloudHeader::new(2, nan.len(), "nan"), &nan);
    let a = answer(&inbox, 2);
    assert_eq!(a.status, NearestAnswer::REJECTED);
    assert!(
        a.reason.get().unwrap().contains("point 11"),
        "{:?}",
        a.reason
    );
    // Too many points.
    let big: Vec<[f32; 3]> = good.iter().cycle().take(6000).copied().collect();
    send_until_received(&publisher, CloudHeader::new(3, big.len(), "big"), &big);
    let a = answer(&inbox, 3);
    assert_eq!(a.status, NearestAnswer::REJECTED);
    assert!(
        a.reason.get().unwrap().contains("limit of 5000"),
        "{:?}",
        a.reason
    );
    // Still running: a good cloud is registered and its near twin named.
    send_until_received(
        &publisher,
        CloudHeader::new(4, good.len(), "new-peg"),
        &good,
    );
    let a = answer(&inbox, 4);
    assert_eq!(a.status, NearestAnswer::OK, "{:?}", a.reason);
    assert_eq!(a.object.get(), Some("new-peg"));
    let nearest = a.nearest.get().unwrap_or("");
    assert!(
        nearest == "peg-xl" || nearest == "peg",
        "a fresh sample of peg-xl should be nearest the peg pair, got {nearest}"
    );
    assert!(a.registered_seq > 0);
    actor.interrupt();
    let semantic = ok(&data, &["memory", "semantic", "--json"]);
    assert!(semantic.contains("new-peg"), "{semantic}");
    for refused in ["liar", "nan", "big"] {
        assert!(!semantic.contains(&format!("\"{refused}\"")), "{semantic}");
    }
}

/// A Python that can `import iceoryx2`: `$PYTHON` if set, else a virtual environment
/// under the target directory that this test makes once (`python3 -m venv`, then
/// `pip install iceoryx2==0.10.0`, the crate's version), so `cargo test` needs nothing
/// installed by hand and leaves the system's Python alone.
fn python_with_iceoryx2() -> String {
    let imports = |python: &str| {
        Command::new(python)
            .args(["-c", "import iceoryx2"])
            .status()
            .is_ok_and(|s| s.success())
    };
    if let Some(python) = std::env::var("PYTHON").ok().filter(|p| !p.is_empty()) {
        assert!(imports(&python), "$PYTHON={python} cannot import iceoryx2");
        return python;
    }
    let venv = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("py-iceoryx2");
    let python = venv.join("bin/python").to_string_lossy().into_owned();
    if imports(&python) {
        return python;
    }
    let made = Command::new("python3")
        .args(["-m", "venv"])
        .arg(&venv)
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        made,
        "python3 -m venv {} failed (is python3 installed?)",
        venv.display()
    );
    let installed = Command::new(&python)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "iceoryx2==0.10.0",
        ])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        installed && imports(&python),
        "installing iceoryx2==0.10.0 into {} failed (is PyPI reachable?)",
        venv.display()
    );
    python
}

#[test]
fn the_python_vision_publisher_registers_a_part_and_hears_its_nearest() {
    let python = python_with_iceoryx2();
    let domain = fresh_domain();
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let ply = part_cloud(dir.path(), "bracket", false);
    let actor = Actor::start(&domain, &data, &["actor", "similarity"]);
    let out = Command::new(&python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/vision_publisher.py"
        ))
        .args([
            "--ply",
            ply.to_str().unwrap(),
            "--name",
            "camera-part",
            "--domain",
            &domain,
        ])
        .args(["--timeout", "30"])
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "publisher failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let reply: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    assert_eq!(reply["accepted"], true);
    assert_eq!(reply["object"], "camera-part");
    let nearest = reply["nearest"].as_str().unwrap().to_string();
    assert!(
        nearest == "bracket" || nearest == "bracket-vhacd",
        "a bracket's cloud should be nearest a bracket, got {nearest}"
    );
    actor.interrupt();
    let semantic: serde_json::Value =
        serde_json::from_str(&ok(&data, &["memory", "semantic", "--json"])).unwrap();
    let text = semantic.to_string();
    assert!(
        text.contains("camera-part") && text.contains("engram/vision/cloud"),
        "{text}"
    );
}

#[test]
fn a_second_life_on_the_same_data_directory_is_refused() {
    let domain = fresh_domain();
    let dir = tempfile::tempdir().unwrap();
    // A similarity actor holds the data directory (as a life would).
    let actor = Actor::start(&domain, dir.path(), &["actor", "similarity"]);
    let out = run_in(&domain, dir.path(), &["life", "--quick"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("in use") || err.contains("ocked"), "{err}");
    actor.interrupt();
}
