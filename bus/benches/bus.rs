//! A 100 000-point cloud from one thread to another: through iceoryx2 (written in place
//! in shared memory, readable in place) against the same bytes through a copy (a Unix
//! socket, and a channel of cloned buffers). Medians over many clouds, one run.
//!
//! `cargo bench -p engram-bus --bench bus`

use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use engram_bus::payload::CloudHeader;
use engram_bus::{Bus, Point};

const POINTS: usize = 100_000;
const ROUNDS: usize = 300;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn cloud() -> Vec<[f32; 3]> {
    (0..POINTS)
        .map(|i| {
            let t = i as f32 * 0.001;
            [t.cos(), t.sin(), t * 0.01]
        })
        .collect()
}

/// What the subscriber does with a cloud either way: read every point once.
fn consume(points: &[[f32; 3]]) -> f32 {
    points.iter().map(|p| p[0] + p[1] + p[2]).sum()
}

/// Microseconds since `base`, carried in the messages to time them across threads.
fn now_us(base: Instant) -> u64 {
    base.elapsed().as_nanos() as u64
}

fn iceoryx2(base: Instant, source: &[[f32; 3]], write_in_place: bool) -> (f64, f64) {
    engram_bus::domain::use_domain(&format!("bench{}", std::process::id())).expect("domain");
    let (tx, rx) = mpsc::channel::<f64>();
    let (ready_tx, ready_rx) = mpsc::channel::<()>();
    let receiver = std::thread::spawn(move || {
        let bus = Bus::join("bench-sub").expect("bus");
        let inbox = bus
            .inbox::<engram_bus::Clouds>(engram_bus::Topic::VisionCloud)
            .expect("inbox");
        ready_tx.send(()).expect("ready");
        for _ in 0..ROUNDS {
            let lat = inbox
                .next_with(Duration::from_secs(5), |h, points| {
                    // The points are readable here, where they lie.
                    let lat = (now_us(base) - h.frame) as f64 / 1e3;
                    std::hint::black_box(consume(points));
                    lat
                })
                .expect("receive")
                .expect("a cloud within 5 s");
            tx.send(lat).expect("send");
        }
    });
    ready_rx.recv().expect("subscriber ready");
    let bus = Bus::join("bench-pub").expect("bus");
    let publisher = bus.cloud_publisher(POINTS).expect("publisher");
    std::thread::sleep(Duration::from_millis(100));
    let mut lat = Vec::with_capacity(ROUNDS);
    for _ in 0..ROUNDS {
        // In place: the producer writes each point straight into the loan (a camera
        // driver filling its buffer); the clock starts when the cloud is complete.
        // Copied in: the clock starts before copying a ready Vec into the loan.
        let start = now_us(base);
        publisher
            .send_with(POINTS, |slots| {
                for (s, p) in slots.iter_mut().zip(source) {
                    s.write(Point {
                        x: p[0],
                        y: p[1],
                        z: p[2],
                    });
                }
                let stamp = if write_in_place { now_us(base) } else { start };
                CloudHeader::new(stamp, POINTS, "bench")
            })
            .expect("send");
        lat.push(rx.recv().expect("latency"));
    }
    receiver.join().expect("receiver");
    let med = median(lat.clone());
    (med, lat.iter().copied().fold(f64::INFINITY, f64::min))
}

fn socket(base: Instant, source: &[[f32; 3]]) -> f64 {
    let (mut a, mut b) = UnixStream::pair().expect("socket pair");
    let (tx, rx) = mpsc::channel::<f64>();
    let bytes_len = POINTS * 12 + 8;
    let receiver = std::thread::spawn(move || {
        let mut buf = vec![0u8; bytes_len];
        let mut points = vec![[0f32; 3]; POINTS];
        for _ in 0..ROUNDS {
            b.read_exact(&mut buf).expect("read");
            let sent = u64::from_le_bytes(buf[..8].try_into().expect("8 bytes"));
            for (p, c) in points.iter_mut().zip(buf[8..].chunks_exact(12)) {
                for (k, v) in p.iter_mut().enumerate() {
                    *v = f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().expect("4 bytes"));
                }
            }
            // The points are readable only now: copied out of the socket and decoded.
            let lat = (now_us(base) - sent) as f64 / 1e3;
            std::hint::black_box(consume(&points));
            tx.send(lat).expect("send");
        }
    });
    let mut out = vec![0u8; bytes_len];
    let mut lat = Vec::with_capacity(ROUNDS);
    for _ in 0..ROUNDS {
        let start = now_us(base);
        out[..8].copy_from_slice(&start.to_le_bytes());
        for (c, p) in out[8..].chunks_exact_mut(12).zip(source) {
            for k in 0..3 {
                c[4 * k..4 * k + 4].copy_from_slice(&p[k].to_le_bytes());
            }
        }
        a.write_all(&out).expect("write");
        lat.push(rx.recv().expect("latency"));
    }
    receiver.join().expect("receiver");
    median(lat)
}

fn channel(base: Instant, source: &[[f32; 3]]) -> f64 {
    let (tx, rx) = mpsc::channel::<(u64, Vec<[f32; 3]>)>();
    let (ltx, lrx) = mpsc::channel::<f64>();
    let receiver = std::thread::spawn(move || {
        for _ in 0..ROUNDS {
            let (sent, points) = rx.recv().expect("cloud");
            let lat = (now_us(base) - sent) as f64 / 1e3;
            std::hint::black_box(consume(&points));
            ltx.send(lat).expect("send");
        }
    });
    let mut lat = Vec::with_capacity(ROUNDS);
    for _ in 0..ROUNDS {
        let start = now_us(base);
        tx.send((start, source.to_vec())).expect("send");
        lat.push(lrx.recv().expect("latency"));
    }
    receiver.join().expect("receiver");
    median(lat)
}

fn main() {
    let base = Instant::now();
    let source = cloud();
    let (in_place, in_place_min) = iceoryx2(base, &source, true);
    let (copied_in, _) = iceoryx2(base, &source, false);
    let sock = socket(base, &source);
    let chan = channel(base, &source);
    println!("{POINTS}-point cloud ({} KiB), from complete at the publisher to readable as points at the subscriber, median of {ROUNDS}:", POINTS * 12 / 1024);
    println!("  iceoryx2, written in place      {in_place:9.1} µs (min {in_place_min:.1})");
    println!("  iceoryx2, copied into the loan  {copied_in:9.1} µs");
    println!(
        "  Unix socket (serialise + copy)  {sock:9.1} µs   → zero-copy is {:.1}× faster",
        sock / in_place
    );
    println!(
        "  channel of cloned Vec           {chan:9.1} µs   → zero-copy is {:.1}× faster",
        chan / in_place
    );
}
