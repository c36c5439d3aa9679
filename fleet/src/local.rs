//! A local `nats-server` with JetStream, for a fleet on one machine, the tests and the
//! benchmark: started, killed and restarted on the same storage directory.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::error::FleetError;

/// The `nats-server` to run: `$ENGRAM_NATS_SERVER`, else the first on `PATH`, else
/// Debian's `/usr/sbin/nats-server`.
pub fn find_nats_server() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ENGRAM_NATS_SERVER").filter(|p| !p.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/sbin"), PathBuf::from("/usr/local/sbin")])
        .map(|d| d.join("nats-server"))
        .find(|p| p.is_file())
}

/// How to start one server.
#[derive(Debug, Clone)]
pub struct ServerOptions {
    /// Client port on 127.0.0.1.
    pub port: u16,
    /// JetStream's storage directory (kept across restarts).
    pub store_dir: PathBuf,
    /// For a cluster: this server's name, its route port, and the other servers' route ports.
    pub cluster: Option<(String, u16, Vec<u16>)>,
}

/// A running `nats-server` child process.
#[derive(Debug)]
pub struct NatsServer {
    binary: PathBuf,
    options: ServerOptions,
    child: Option<Child>,
}

/// A free TCP port on 127.0.0.1 (bound and released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or(0)
}

/// Whether a NATS server answers on `port` of 127.0.0.1: it greets every connection
/// with an `INFO` line. A bare TCP connect is not proof: on Linux a connect to an
/// unbound local port may pick that same port as its source and connect to itself.
fn answers_nats(port: u16) -> bool {
    let address = (std::net::Ipv4Addr::LOCALHOST, port).into();
    let Ok(mut stream) = std::net::TcpStream::connect_timeout(&address, Duration::from_secs(1))
    else {
        return false;
    };
    let _ = stream.set_read_timeout(Some(Duration::from_secs(2)));
    let mut greeting = [0u8; 4];
    std::io::Read::read_exact(&mut stream, &mut greeting).is_ok() && &greeting == b"INFO"
}

impl NatsServer {
    /// Starts `binary` with `options` and waits until it accepts connections.
    pub fn start(binary: &Path, options: ServerOptions) -> Result<NatsServer, FleetError> {
        let mut server = NatsServer {
            binary: binary.to_owned(),
            options,
            child: None,
        };
        server.restart()?;
        Ok(server)
    }

    /// The client URL.
    pub fn url(&self) -> String {
        format!("nats://127.0.0.1:{}", self.options.port)
    }

    /// Kills the server at once (SIGKILL), as a crash would.
    pub fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// (Re)starts the server on the same port and storage; waits until it listens.
    pub fn restart(&mut self) -> Result<(), FleetError> {
        self.kill();
        let o = &self.options;
        std::fs::create_dir_all(&o.store_dir)
            .map_err(|e| FleetError::Io(format!("creating {}: {e}", o.store_dir.display())))?;
        let mut cmd = Command::new(&self.binary);
        cmd.args(["-a", "127.0.0.1", "-p", &o.port.to_string(), "-js", "-sd"])
            .arg(&o.store_dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        if let Some((name, route, peers)) = &o.cluster {
            let routes: Vec<String> = peers
                .iter()
                .map(|p| format!("nats://127.0.0.1:{p}"))
                .collect();
            cmd.args(["--name", name, "--cluster_name", "engram"])
                .args(["--cluster", &format!("nats://127.0.0.1:{route}")])
                .args(["--routes", &routes.join(",")]);
        }
        let child = cmd
            .spawn()
            .map_err(|e| FleetError::Io(format!("starting {}: {e}", self.binary.display())))?;
        self.child = Some(child);
        let deadline = Instant::now() + Duration::from_secs(10);
        while !answers_nats(o.port) {
            if let Some(Ok(Some(status))) = self.child.as_mut().map(Child::try_wait) {
                self.child = None;
                return Err(FleetError::Io(format!(
                    "nats-server on port {} exited before it listened ({status}; port in use?)",
                    o.port
                )));
            }
            if Instant::now() > deadline {
                return Err(FleetError::Io(format!(
                    "nats-server on port {} did not start within 10 s",
                    o.port
                )));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }
}

impl Drop for NatsServer {
    fn drop(&mut self) {
        self.kill();
    }
}
