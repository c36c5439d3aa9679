//! Similarity latency: PointNet embedding (both T-Nets), Chamfer and D2 on 1024 points.
//!
//! `cargo bench -p engram-similarity --bench similarity`. Medians.

use std::time::Instant;

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use engram_rng::Rng;
use engram_similarity::{baseline, cloud, dataset, fused::FastEmbedder, pointnet::PointNet};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut rng = Rng::new(1);
    let a = cloud::normalise(&dataset::instance(3, 1024, &mut rng)).unwrap();
    let b = cloud::normalise(&dataset::instance(5, 1024, &mut rng)).unwrap();
    let varmap = VarMap::new();
    let model = PointNet::new(
        22,
        VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
    )
    .unwrap();
    let one = vec![a.clone()];
    model.embed(&one, &Device::Cpu).unwrap();
    let mut t_embed = Vec::new();
    for _ in 0..30 {
        let t = Instant::now();
        std::hint::black_box(model.embed(&one, &Device::Cpu).unwrap());
        t_embed.push(t.elapsed().as_secs_f64());
    }
    let fast = FastEmbedder::new(&model).unwrap();
    let mut t_fast = Vec::new();
    for _ in 0..30 {
        let t = Instant::now();
        std::hint::black_box(fast.embed(&a));
        t_fast.push(t.elapsed().as_secs_f64());
    }
    let mut t_chamfer = Vec::new();
    for _ in 0..30 {
        let t = Instant::now();
        std::hint::black_box(baseline::chamfer(&a, &b));
        t_chamfer.push(t.elapsed().as_secs_f64());
    }
    let mut t_d2 = Vec::new();
    for s in 0..30 {
        let t = Instant::now();
        std::hint::black_box(baseline::d2_histogram(&a, s));
        t_d2.push(t.elapsed().as_secs_f64());
    }
    println!(
        "PointNet embedding, 1024 points, both T-Nets, folded: median {:.2} ms (30 runs)",
        1e3 * median(t_fast)
    );
    println!(
        "  the same through candle's layers (batch norm unfolded): median {:.2} ms",
        1e3 * median(t_embed)
    );
    println!(
        "Chamfer distance, 1024 × 1024 points:        median {:.2} ms",
        1e3 * median(t_chamfer)
    );
    println!(
        "D2 histogram, {} pairs:                     median {:.2} ms",
        baseline::D2_PAIRS,
        1e3 * median(t_d2)
    );
}
