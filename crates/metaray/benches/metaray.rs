//! Criterion benchmarks: BVH build by ball count, tracing of the paper-1k demo, and users' dense
//! data (SPH fluid, molecule): build and shaded trace; the anisotropy pass.
//! `metaray bench` prints the fuller table recorded in docs/performance.md.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use metaray::backend::Backend;
use metaray::bvh::{self, BuildParams};
use metaray::frame::{Aov, RenderSettings};
use metaray::kernel::Kernel;
use metaray::render::CpuBackend;
use metaray::scene::{demo_seed, swirling_clusters, Demo};
use metaray::testing::workload::Workload;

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
            denoise: false,
            guides: false,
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

/// Dense data as users bring it: the build, and a shaded 240×180 frame.
fn dense(c: &mut Criterion) {
    let mut group = c.benchmark_group("dense");
    group.sample_size(10);
    for workload in [Workload::DenseFluid(20_000), Workload::Molecule(20_000)] {
        let scene = workload.scene(4.0 / 3.0);
        let params = BuildParams::fast();
        group.throughput(Throughput::Elements(scene.balls.len() as u64));
        group.bench_function(format!("build/{}", workload.name()), |b| {
            b.iter(|| scene.build_bvh(&params).unwrap())
        });
        let bvh = scene.build_bvh(&params).unwrap();
        let settings = RenderSettings::new(240, 180);
        group.throughput(Throughput::Elements(240 * 180));
        group.bench_function(format!("shaded_240x180/{}", workload.name()), |b| {
            b.iter(|| {
                CpuBackend
                    .render_frame(&scene, &bvh, &settings, &|_| {})
                    .unwrap()
            })
        });
    }
    group.finish();
}

/// Yu & Turk's anisotropy pass alone (neighbour sums, eigen-decompositions, stretches) on the
/// dense fluid, the part of the anisotropic frame that the isotropic one does not have.
fn anisotropy(c: &mut Criterion) {
    use metaray::model::anisotropy::{anisotropic_kernels, AnisotropyParams, Watch};
    let mut group = c.benchmark_group("anisotropy");
    group.sample_size(20);
    let workload = Workload::DenseFluid(20_000);
    let scene = workload.scene(4.0 / 3.0);
    group.throughput(Throughput::Elements(scene.balls.len() as u64));
    group.bench_function(format!("pass/{}", workload.name()), |b| {
        b.iter(|| {
            anisotropic_kernels(&scene.balls, &AnisotropyParams::default(), Watch::none()).unwrap()
        })
    });
    group.finish();
}

/// Particle files of 1M points as simulators write them, written once to a temporary folder.
fn load(c: &mut Criterion) {
    use glam::Vec3;
    use metaray::particles::{bgeo, read_particles, Attribute, Particles};
    const N: usize = 1_000_000;
    let dir = tempfile::tempdir().unwrap();
    let position = |i: usize| {
        Vec3::new(
            (i % 100) as f32,
            ((i / 100) % 100) as f32,
            (i / 10_000) as f32,
        ) * 0.1
    };
    // Binary PLY: x, y, z, radius, density.
    let mut ply = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {N}\nproperty float x\nproperty float y\n\
         property float z\nproperty float radius\nproperty float density\nend_header\n"
    )
    .into_bytes();
    for i in 0..N {
        let p = position(i);
        for v in [p.x, p.y, p.z, 0.05, 1000.0] {
            ply.extend_from_slice(&v.to_le_bytes());
        }
    }
    let ply_path = dir.path().join("fluid.ply");
    std::fs::write(&ply_path, ply).unwrap();
    // Legacy binary VTK (big-endian): points and a density array.
    let mut vtk =
        format!("# vtk DataFile Version 3.0\nfluid\nBINARY\nDATASET POLYDATA\nPOINTS {N} float\n")
            .into_bytes();
    for i in 0..N {
        let p = position(i);
        for v in [p.x, p.y, p.z] {
            vtk.extend_from_slice(&v.to_be_bytes());
        }
    }
    vtk.extend_from_slice(
        format!("\nPOINT_DATA {N}\nSCALARS density float 1\nLOOKUP_TABLE default\n").as_bytes(),
    );
    for _ in 0..N {
        vtk.extend_from_slice(&1000f32.to_be_bytes());
    }
    vtk.push(b'\n');
    let vtk_path = dir.path().join("fluid.vtk");
    std::fs::write(&vtk_path, vtk).unwrap();
    let bgeo_path = dir.path().join("fluid.bgeo");
    let particles = Particles {
        positions: (0..N).map(position).collect(),
        attributes: vec![Attribute::scalar("density", vec![1000.0; N])],
        default_radius_scale: 1.0,
    };
    std::fs::write(&bgeo_path, bgeo::write(&particles)).unwrap();

    let mut group = c.benchmark_group("load_1m");
    group.sample_size(10);
    group.throughput(Throughput::Elements(N as u64));
    for (name, path) in [
        ("ply_binary", &ply_path),
        ("vtk_legacy_binary", &vtk_path),
        ("bgeo", &bgeo_path),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let p = read_particles(path, None).unwrap();
                assert_eq!(p.positions.len(), N);
                p
            })
        });
    }
    group.finish();
}

criterion_group!(benches, build, trace, dense, anisotropy, load);
criterion_main!(benches);
