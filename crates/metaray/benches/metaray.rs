//! Criterion benchmarks: BVH build by ball count, and tracing of the paper-1k demo.
//! `metaray bench` prints the fuller table recorded in docs/performance.md.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use metaray::bvh::{self, BuildParams};
use metaray::kernel::Kernel;
use metaray::render::{Aov, Backend, CpuBackend, RenderSettings};
use metaray::scene::{demo_seed, swirling_clusters, Demo};

fn build(c: &mut Criterion) {
    let mut group = c.benchmark_group("bvh_build");
    group.sample_size(10);
    for count in [1_000usize, 10_000, 100_000] {
        let balls = swirling_clusters(count, demo_seed(count), 0.0);
        group.throughput(Throughput::Elements(count as u64));
        group.bench_with_input(BenchmarkId::from_parameter(count), &balls, |b, balls| {
            b.iter(|| bvh::build(balls.clone(), Kernel::Povray, 0.5, &BuildParams::fast()).unwrap())
        });
    }
    group.finish();
}

fn trace(c: &mut Criterion) {
    let mut group = c.benchmark_group("trace_paper_1k_320x240");
    group.sample_size(10);
    let scene = Demo::Paper1k.scene(0.0, 4.0 / 3.0);
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    for (name, aov, depth) in [("primary", Some(Aov::Mask), 0), ("shaded", None, 3)] {
        let settings = RenderSettings {
            width: 320,
            height: 240,
            spp: 1,
            max_depth: depth,
            aov,
        };
        group.throughput(Throughput::Elements(320 * 240));
        group.bench_function(name, |b| {
            b.iter(|| {
                CpuBackend
                    .render_frame(&scene, &bvh, &settings, &|_| {})
                    .unwrap()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, build, trace);
criterion_main!(benches);
