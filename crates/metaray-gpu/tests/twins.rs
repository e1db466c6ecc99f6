//! The sweep's functions in WGSL against their Rust twins, one by one (not through whole images):
//! the field along a ray (`excess`, twin of `trace::ray_field`), the root refinement
//! (`refine_root`) over brackets, and a segment's bound (`segment_bound`, with the sweep's
//! decision `segment_may_cross` from outside and inside) over seeded random balls and segments,
//! in every kernel, and the order of the sweep's events (`twin_sweep_events`, twin of
//! `trace::sweep_events`: the filing of balls, `next_event`, `advance_to`). The entry point is
//! `shaders/twins.wgsl`, appended to the tracer's WGSL in this test only. Runs on whatever adapter
//! there is (llvmpipe in CI); skipped only when there is none, unless METARAY_REQUIRE_GPU is set.

use bytemuck::{Pod, Zeroable};
use metaray::kernel::Kernel;
use metaray::random::SplitMix64;
use metaray::trace::{ray_field, refine_root, segment_bound, sweep_events, RayBall};
use metaray_gpu::layout::FrameParams;
use metaray_gpu::{AdapterChoice, GpuContext};

mod common;

const SHADER: &str = concat!(
    include_str!("../shaders/common.wgsl"),
    include_str!("../shaders/trace.wgsl"),
    include_str!("../shaders/twins.wgsl"),
);

/// `TwinCase` of `shaders/twins.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct TwinCase {
    a: f32,
    b: f32,
    first: u32,
    count: u32,
    tolerance: f32,
    pad: [u32; 3],
}

const THRESHOLD: f32 = 0.5;
const TOLERANCE: f32 = 1e-5;

/// A few seeded balls near a ray.
fn random_balls(rng: &mut SplitMix64) -> Vec<RayBall> {
    let count = 1 + (rng.next_u64() % 8) as usize;
    (0..count)
        .map(|_| {
            let radius = 0.5 + 1.5 * rng.next_f32();
            let miss = 0.9 * radius * rng.next_f32();
            let negative = rng.next_f32() < 0.15;
            RayBall {
                center_t: 10.0 * rng.next_f32(),
                miss_sq: miss * miss,
                inv_r2: 1.0 / (radius * radius),
                strength: if negative { -0.5 } else { 0.5 + rng.next_f32() },
            }
        })
        .collect()
}

fn push_case(
    cases: &mut Vec<TwinCase>,
    balls: &mut Vec<RayBall>,
    these: Vec<RayBall>,
    a: f32,
    b: f32,
) {
    cases.push(TwinCase {
        a,
        b,
        first: balls.len() as u32,
        count: these.len() as u32,
        tolerance: TOLERANCE,
        pad: [0; 3],
    });
    balls.extend(these);
}

/// Seeded cases: a few balls near a ray, and the first interval of a fine sampling where the
/// field crosses the threshold.
fn cases(kernel: Kernel, seed: u64) -> (Vec<TwinCase>, Vec<RayBall>) {
    let mut rng = SplitMix64(seed);
    let (mut cases, mut balls) = (Vec::new(), Vec::new());
    while cases.len() < 200 {
        let these = random_balls(&mut rng);
        let g = |t: f32| ray_field(kernel, &these, t) - THRESHOLD;
        let step = 0.05;
        let bracket = (0..360)
            .map(|i| -3.0 + step * i as f32)
            .find(|&t| (g(t) > 0.0) != (g(t + step) > 0.0));
        if let Some(a) = bracket {
            push_case(&mut cases, &mut balls, these, a, a + step);
        }
    }
    (cases, balls)
}

/// Seeded segments of any length over a few balls.
fn segment_cases(seed: u64) -> (Vec<TwinCase>, Vec<RayBall>) {
    let mut rng = SplitMix64(seed);
    let (mut cases, mut balls) = (Vec::new(), Vec::new());
    for _ in 0..300 {
        let these = random_balls(&mut rng);
        let a = -3.0 + 15.0 * rng.next_f32();
        let b = a + 0.01 + 3.0 * rng.next_f32();
        push_case(&mut cases, &mut balls, these, a, b);
    }
    (cases, balls)
}

/// Runs `entry_point` on `cases`; `per_case` times four numbers a case (see
/// `shaders/twins.wgsl`). An entry point that reads no frame parameters (the kernel and the
/// threshold) has an empty group 0 in its layout.
fn run_on_device(
    ctx: &GpuContext,
    entry_point: &str,
    kernel: Kernel,
    cases: &[TwinCase],
    balls: &[RayBall],
    per_case: usize,
) -> Vec<[f32; 4]> {
    let params = FrameParams {
        threshold: THRESHOLD,
        kernel: kernel as u32,
        ..FrameParams::zeroed()
    };
    let params_buffer = common::storage(ctx, "twin params", bytemuck::bytes_of(&params));
    let cases_buffer = common::storage(ctx, "twin cases", bytemuck::cast_slice(cases));
    let packed: Vec<[f32; 4]> = balls
        .iter()
        .map(|b| [b.center_t, b.miss_sq, b.inv_r2, b.strength])
        .collect();
    let balls_buffer = common::storage(ctx, "twin balls", bytemuck::cast_slice(&packed));
    let reads_params = entry_point != "twin_sweep_events";
    let frame_buffers = [(0, &params_buffer)];
    common::run_entry_point(
        ctx,
        SHADER,
        entry_point,
        &frame_buffers[..usize::from(reads_params)],
        &[(0, &cases_buffer), (1, &balls_buffer)],
        (2, cases.len() * per_case),
        cases.len(),
    )
}

/// The device, or `None` (skipped) when this machine has no adapter at all.
fn context() -> Option<GpuContext> {
    match GpuContext::new(AdapterChoice::Any) {
        Ok(ctx) => Some(ctx),
        Err(e) if std::env::var_os("METARAY_REQUIRE_GPU").is_none() => {
            eprintln!("skipped: {e}");
            None
        }
        Err(e) => panic!("METARAY_REQUIRE_GPU is set but {e}"),
    }
}

#[test]
fn the_segment_bound_matches_its_rust_twin_from_both_sides() {
    let Some(ctx) = context() else { return };
    for (seed, kernel) in Kernel::ALL.into_iter().enumerate() {
        let (cases, balls) = segment_cases(seed as u64 + 11);
        let device = run_on_device(&ctx, "twin_segment_bound", kernel, &cases, &balls, 1);
        let mut decided = [0usize; 2];
        for (case, [outside, inside, may_out, may_in]) in cases.iter().zip(device) {
            let these = &balls[case.first as usize..(case.first + case.count) as usize];
            for (starts_inside, gpu, may) in [(false, outside, may_out), (true, inside, may_in)] {
                let cpu = segment_bound(kernel, these.iter(), case.a, case.b, starts_inside);
                assert!(
                    (gpu - cpu).abs() <= 1e-5 * (1.0 + cpu.abs()),
                    "{kernel:?}: the bound over [{}, {}] from {} is {gpu} on the device, {cpu} on the CPU",
                    case.a,
                    case.b,
                    if starts_inside { "inside" } else { "outside" }
                );
                // The decision, where the bound is not within rounding of the threshold.
                if (cpu - THRESHOLD).abs() > 1e-4 {
                    let cpu_may = if starts_inside {
                        cpu <= THRESHOLD
                    } else {
                        cpu > THRESHOLD
                    };
                    assert_eq!(may == 1.0, cpu_may, "{kernel:?}: segment_may_cross differs");
                    decided[usize::from(cpu_may)] += 1;
                }
            }
        }
        // The cases test both decisions.
        assert!(
            decided[0] > 20 && decided[1] > 20,
            "{kernel:?}: {decided:?}"
        );
    }
}

#[test]
fn excess_and_refine_root_match_their_rust_twins() {
    let Some(ctx) = context() else { return };
    for (seed, kernel) in Kernel::ALL.into_iter().enumerate() {
        let (cases, balls) = cases(kernel, seed as u64 + 1);
        let device = run_on_device(
            &ctx,
            "twin_excess_and_refine_root",
            kernel,
            &cases,
            &balls,
            1,
        );
        for (case, [ga, gb, root, _]) in cases.iter().zip(device) {
            let these = &balls[case.first as usize..(case.first + case.count) as usize];
            let g = |t: f32| ray_field(kernel, these, t) - THRESHOLD;
            let (cpu_ga, cpu_gb) = (g(case.a), g(case.b));
            for (what, gpu, cpu) in [("excess(a)", ga, cpu_ga), ("excess(b)", gb, cpu_gb)] {
                assert!(
                    (gpu - cpu).abs() <= 1e-5 * (1.0 + cpu.abs()),
                    "{kernel:?}: {what} is {gpu} on the device, {cpu} on the CPU"
                );
            }
            let cpu_root = refine_root(g, case.a, cpu_ga, case.b, cpu_gb, TOLERANCE);
            assert!(
                (root - cpu_root).abs() <= 2.0 * TOLERANCE,
                "{kernel:?}: the root over [{}, {}] is {root} on the device, {cpu_root} on the CPU",
                case.a,
                case.b
            );
            assert!(
                (case.a - 1e-6..=case.b + 1e-6).contains(&root),
                "{kernel:?}: the root leaves its bracket"
            );
        }
    }
}

#[test]
fn the_sweeps_events_match_their_rust_twin() {
    let Some(ctx) = context() else { return };
    let (cases, balls) = segment_cases(31);
    let device = run_on_device(&ctx, "twin_sweep_events", Kernel::Povray, &cases, &balls, 2);
    let mut filed = [0usize; 2];
    for (case, pair) in cases.iter().zip(device.chunks(2)) {
        let these = &balls[case.first as usize..(case.first + case.count) as usize];
        let chords: Vec<(f32, f32, RayBall)> = these
            .iter()
            .map(|b| {
                let half_chord = (1.0 / b.inv_r2 - b.miss_sq).max(0.0).sqrt();
                (b.center_t - half_chord, b.center_t + half_chord, *b)
            })
            .collect();
        for &(enter, exit, _) in &chords {
            if exit > case.a {
                filed[usize::from(enter > case.a)] += 1;
            }
        }
        let cpu = sweep_events(case.a, &chords, 8);
        let gpu: Vec<f32> = pair
            .iter()
            .flatten()
            .copied()
            .take_while(|&t| t < 1e38)
            .collect();
        assert_eq!(
            gpu.len(),
            cpu.len(),
            "from {}: {gpu:?} on the device, {cpu:?} on the CPU",
            case.a
        );
        for (g, c) in gpu.iter().zip(&cpu) {
            assert!(
                (g - c).abs() <= 1e-5 * (1.0 + c.abs()),
                "from {}: {gpu:?} on the device, {cpu:?} on the CPU",
                case.a
            );
        }
    }
    // The cases file balls both active at the start and pending.
    assert!(filed[0] > 50 && filed[1] > 50, "{filed:?}");
}

/// The harness is WGSL the validator accepts (checked without a device).
#[test]
fn the_twins_harness_validates() {
    let module = naga::front::wgsl::parse_str(SHADER)
        .unwrap_or_else(|e| panic!("{}", e.emit_to_string(SHADER)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{e:?}"));
}
