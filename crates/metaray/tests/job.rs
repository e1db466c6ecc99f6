//! The render job: resolution (flags over scene file over defaults, with where each value came
//! from), the frame loop, and the CPU fallback after a device failure.

use glam::Vec3;
use metaray::backend::{Backend, CpuFallback};
use metaray::backend::{FnSink, FrameSink};
use metaray::bvh::Bvh;
use metaray::error::SettingOrigin;
use metaray::frame::{Frame, FrameImage, RenderSettings};
use metaray::job::{OnError, Overrides, RenderJob, Source};
use metaray::model::Ball;
use metaray::render::CpuBackend;
use metaray::scene::Scene;
use metaray::scene_file::SceneFile;
use metaray::Error;
use std::path::Path;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

fn small(overrides: Overrides) -> Overrides {
    Overrides {
        width: Some(24),
        height: Some(18),
        ..overrides
    }
}

fn pixels(frame: &Frame) -> Vec<[f32; 3]> {
    match &frame.image {
        FrameImage::Shaded(c) => c.iter().map(|p| p.to_array()).collect(),
        _ => panic!("a color frame"),
    }
}

fn render_all(backend: &dyn Backend, job: &RenderJob) -> Vec<(u32, Frame)> {
    let frames = Mutex::new(Vec::new());
    backend
        .render_frames(
            job,
            &mut FnSink(|n, f| {
                frames.lock().unwrap().push((n, f));
                Ok(())
            }),
        )
        .unwrap();
    frames.into_inner().unwrap()
}

#[test]
fn given_values_beat_the_scene_file_which_beats_the_defaults() {
    let text = "[surface]\nthreshold = 0.4\nkernel = \"wyvill\"\n[material]\nmirror = 0.2\n[image]\nsamples = 2\n";
    let file = SceneFile::parse(text, Path::new("look.toml")).unwrap();
    let job = RenderJob::resolve(
        Some(&file),
        &small(Overrides {
            threshold: Some(0.7),
            ..Overrides::default()
        }),
    )
    .unwrap();
    assert_eq!(
        job.look.number(metaray::settings::name::threshold),
        Some(0.7)
    );
    assert_eq!(job.origins["threshold"], SettingOrigin::Caller);
    assert_eq!(job.look.kernel, Some(metaray::kernel::Kernel::Wyvill));
    assert_eq!(
        job.origins["kernel"],
        SettingOrigin::SceneFile {
            path: "look.toml".into(),
            key: "[surface] kernel".into()
        }
    );
    assert_eq!(job.settings.spp, 2);
    assert_eq!(job.look.number(metaray::settings::name::mirror), Some(0.2));
    assert!(!job.origins.contains_key("ior"));
    assert_eq!(job.look.number(metaray::settings::name::ior), None);
    let scene = job.template_scene(&[]).unwrap();
    assert_eq!(scene.threshold, 0.7);
    assert_eq!(scene.material.mirror, 0.2);
    assert!(matches!(job.source, Source::Demo(_)));
}

#[test]
fn errors_name_the_setting_and_where_it_came_from() {
    let file = SceneFile::parse("[material]\nior = 9\n", Path::new("glass.toml")).unwrap();
    let err = RenderJob::resolve(Some(&file), &Overrides::default()).unwrap_err();
    assert_eq!(
        err.to_string(),
        "glass.toml: [material] ior = 9: must be between 1 and 4"
    );
    let err = RenderJob::resolve(
        Some(&file),
        &Overrides {
            ior: Some(0.5),
            ..Overrides::default()
        },
    )
    .unwrap_err();
    match err {
        Error::Setting {
            name,
            origin: SettingOrigin::Caller,
            value,
            ..
        } => assert_eq!((name.as_str(), value.as_str()), ("ior", "0.5")),
        other => panic!("{other}"),
    }
    // Checks made by the settings themselves are attributed too.
    let file = SceneFile::parse("[image]\nmax_depth = 99\n", Path::new("deep.toml")).unwrap();
    let err = RenderJob::resolve(Some(&file), &Overrides::default()).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("deep.toml: [image] max_depth = 99"),
        "{err}"
    );
    for (overrides, needle) in [
        (
            Overrides {
                kernel: Some("gauss".into()),
                ..Overrides::default()
            },
            "kernel = gauss: unknown kernel (expected povray",
        ),
        (
            Overrides {
                on_error: Some("retry".into()),
                ..Overrides::default()
            },
            "on_error = retry",
        ),
        (
            Overrides {
                frames: Some("0..2".into()),
                time: Some(1.0),
                ..Overrides::default()
            },
            "time = 1",
        ),
        (
            Overrides {
                up: Some([0.0, 0.0, 1.0]),
                camera_pos: Some([0.0, 0.0, 5.0]),
                look_at: Some([0.0; 3]),
                ..Overrides::default()
            },
            "parallel",
        ),
    ] {
        let err = RenderJob::resolve(None, &overrides)
            .unwrap_err()
            .to_string();
        assert!(err.contains(needle), "{err} lacks {needle}");
    }
}

#[test]
fn frame_n_of_an_animation_is_the_single_frame_at_its_time() {
    let animation = RenderJob::resolve(
        None,
        &small(Overrides {
            frames: Some("0..6:3".into()),
            fps: Some(2.0),
            mirror: Some(0.5),
            ..Overrides::default()
        }),
    )
    .unwrap();
    let frames = render_all(&CpuBackend, &animation);
    assert_eq!(frames.iter().map(|f| f.0).collect::<Vec<_>>(), vec![0, 3]);
    let single = RenderJob::resolve(
        None,
        &small(Overrides {
            time: Some(1.5),
            fps: Some(2.0),
            mirror: Some(0.5),
            ..Overrides::default()
        }),
    )
    .unwrap();
    let one = render_all(&CpuBackend, &single);
    assert_eq!(pixels(&frames[1].1), pixels(&one[0].1));
    assert_ne!(pixels(&frames[0].1), pixels(&frames[1].1), "the demo moved");
}

#[test]
fn given_balls_render_as_a_scene_around_them() {
    let balls = vec![
        Ball::new(Vec3::ZERO, 2.0, 1.0),
        Ball::new(Vec3::new(1.2, 0.4, 0.0), 2.0, 1.0),
    ];
    let job = RenderJob::resolve(
        None,
        &small(Overrides {
            balls: Some(metaray::model::BallSet::spheres(balls.clone())),
            ..Overrides::default()
        }),
    )
    .unwrap();
    let frame = &render_all(&CpuBackend, &job)[0].1;
    let scene = Scene::around(balls, metaray::kernel::Kernel::Povray, 0.5, 24.0 / 18.0);
    let bvh = scene.build_bvh(&metaray::bvh::BuildParams::fast()).unwrap();
    let direct = CpuBackend
        .render_frame(&scene, &bvh, &RenderSettings::new(24, 18), &|_| {})
        .unwrap();
    assert_eq!(pixels(frame), pixels(&direct));
    let bad = vec![Ball::new(Vec3::ZERO, -1.0, 1.0)];
    assert!(RenderJob::resolve(
        None,
        &Overrides {
            balls: Some(metaray::model::BallSet::spheres(bad)),
            ..Overrides::default()
        }
    )
    .is_err());
}

/// A device that fails on its third frame.
struct FlakyDevice {
    frames: AtomicU32,
}

impl Backend for FlakyDevice {
    fn name(&self) -> String {
        "flaky".into()
    }

    fn render_frame_until(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &std::sync::atomic::AtomicBool,
    ) -> metaray::Result<Frame> {
        if self.frames.fetch_add(1, Ordering::SeqCst) == 2 {
            return Err(Error::Device {
                reason: "lost".into(),
            });
        }
        CpuBackend.render_frame_until(scene, bvh, settings, progress, cancel)
    }
}

#[test]
fn after_a_device_failure_the_cpu_renders_the_remaining_frames() {
    let job = RenderJob::resolve(
        None,
        &small(Overrides {
            frames: Some("0..5".into()),
            ..Overrides::default()
        }),
    )
    .unwrap();
    let told = Arc::new(AtomicU32::new(0));
    let counter = told.clone();
    let backend = CpuFallback {
        primary: FlakyDevice {
            frames: AtomicU32::new(0),
        },
        notice: Box::new(move |e| {
            assert!(e.is_device_failure());
            counter.fetch_add(1, Ordering::SeqCst);
        }),
    };
    let frames = render_all(&backend, &job);
    assert_eq!(
        frames.iter().map(|f| f.0).collect::<Vec<_>>(),
        vec![0, 1, 2, 3, 4]
    );
    assert_eq!(told.load(Ordering::SeqCst), 1);
    let reference = render_all(&CpuBackend, &job);
    for ((n, a), (_, b)) in frames.iter().zip(&reference) {
        assert_eq!(pixels(a), pixels(b), "frame {n}");
    }
    // Without the fallback, the failure ends the job.
    let bare = FlakyDevice {
        frames: AtomicU32::new(0),
    };
    let err = bare
        .render_frames(&job, &mut FnSink(|_, _| Ok(())))
        .unwrap_err();
    assert!(err.is_device_failure());
}

/// A sink that already has some frames and records what it is told.
struct Recorder {
    have: Vec<u32>,
    got: Vec<u32>,
    skipped: Vec<u32>,
}

impl FrameSink for Recorder {
    fn exists(&self, number: u32) -> bool {
        self.have.contains(&number)
    }
    fn frame(&mut self, number: u32, _frame: Frame) -> metaray::Result<()> {
        self.got.push(number);
        Ok(())
    }
    fn skipped(&mut self, number: u32, _error: &Error) {
        self.skipped.push(number);
    }
}

#[test]
fn sequences_skip_what_exists_and_bad_frames_by_policy() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ball = |x: f32| format!("x,y,z,radius\n{x},0,0,1\n0,1,0,1\n");
    std::fs::write(d.join("s_1.csv"), ball(0.0)).unwrap();
    std::fs::write(d.join("s_2.csv"), "x,y,z,radius\n0,nan,0,1\n").unwrap();
    std::fs::write(d.join("s_3.csv"), ball(0.5)).unwrap();
    std::fs::write(d.join("s_4.csv"), ball(1.0)).unwrap();
    let overrides = |on_error: &str| {
        small(Overrides {
            particles: Some(d.join("s_{}.csv")),
            on_error: Some(on_error.into()),
            frames: Some("1..6".into()),
            ..Overrides::default()
        })
    };
    let job = RenderJob::resolve(None, &overrides("skip")).unwrap();
    assert_eq!(job.on_error, OnError::Skip);
    let mut sink = Recorder {
        have: vec![1, 4],
        got: Vec::new(),
        skipped: Vec::new(),
    };
    let report = CpuBackend.render_frames(&job, &mut sink).unwrap();
    assert_eq!(sink.got, vec![3]);
    // Frame 2 is corrupt, frame 5 has no file.
    assert_eq!(sink.skipped, vec![2, 5]);
    assert_eq!(report.existing, vec![1, 4]);
    assert!(
        report.skipped[1].1.contains("no file"),
        "{:?}",
        report.skipped
    );
    let job = RenderJob::resolve(None, &overrides("stop")).unwrap();
    let mut sink = Recorder {
        have: vec![],
        got: Vec::new(),
        skipped: Vec::new(),
    };
    let err = CpuBackend.render_frames(&job, &mut sink).unwrap_err();
    assert!(err.to_string().contains("s_2.csv"), "{err}");
    assert_eq!(sink.got, vec![1]);
}

#[test]
fn a_cancelled_job_stops_within_the_frame() {
    let job = RenderJob::resolve(
        None,
        &small(Overrides {
            frames: Some("0..4".into()),
            ..Overrides::default()
        }),
    )
    .unwrap();
    let rows_after_cancel = AtomicU32::new(0);
    struct CancelAfterRows<'a> {
        job: &'a RenderJob,
        rows_after_cancel: &'a AtomicU32,
        frames: Vec<u32>,
    }
    impl FrameSink for CancelAfterRows<'_> {
        fn rows_done(&self, rows: u32) {
            if self.job.cancel.load(Ordering::SeqCst) {
                self.rows_after_cancel.fetch_add(1, Ordering::SeqCst);
            }
            if rows == 2 && !self.frames.is_empty() {
                self.job.cancel.store(true, Ordering::SeqCst);
            }
        }
        fn frame(&mut self, number: u32, _frame: Frame) -> metaray::Result<()> {
            self.frames.push(number);
            Ok(())
        }
    }
    let mut sink = CancelAfterRows {
        job: &job,
        rows_after_cancel: &rows_after_cancel,
        frames: Vec::new(),
    };
    let err = CpuBackend.render_frames(&job, &mut sink).unwrap_err();
    assert!(matches!(err, Error::Cancelled), "{err}");
    assert_eq!(
        sink.frames,
        vec![0],
        "the cancelled frame is not handed out"
    );
    // Rows already running finish (one per thread at most); the others are never traced.
    assert!(
        rows_after_cancel.load(Ordering::SeqCst) as usize <= rayon::current_num_threads(),
        "{} rows after the cancel",
        rows_after_cancel.load(Ordering::SeqCst)
    );
}

#[test]
fn sph_units_follow_splashsurf() {
    use metaray::kernel::Kernel;
    // A particle in the bulk of a cubic lattice at rest spacing 2r: its field, summed by brute
    // force over a block of the lattice, is what a surface threshold of 1 stands for.
    let r = 0.025f32;
    let support = 2.0 * 2.0 * r;
    let mut balls = Vec::new();
    for i in -4..=4 {
        for j in -4..=4 {
            for k in -4..=4 {
                let p = Vec3::new(i as f32, j as f32, k as f32) * 2.0 * r;
                balls.push(Ball::new(p, support, 1.0));
            }
        }
    }
    let brute = metaray::model::brute_force_field(&balls, &[], Kernel::Cubic, Vec3::ZERO);
    let rest = metaray::job::rest_field(Kernel::Cubic, support, 2.0 * r);
    assert!((brute - rest).abs() < 1e-4 * rest, "{brute} vs {rest}");

    let job = RenderJob::resolve(
        None,
        &small(Overrides {
            balls: Some(metaray::model::BallSet::spheres(vec![Ball::new(
                Vec3::ZERO,
                1.0,
                1.0,
            )])),
            particle_radius: Some(r),
            ..Overrides::default()
        }),
    )
    .unwrap();
    assert_eq!(job.look.kernel, Some(Kernel::Cubic));
    assert!(
        (job.look.number(metaray::settings::name::threshold).unwrap() - 0.6 * rest).abs() < 1e-6
    );
    match &job.source {
        Source::Balls(b) => assert_eq!(b.balls[0].support_radius, support),
        other => panic!("{other:?}"),
    }
    for (overrides, needle) in [
        (
            Overrides {
                particles: Some("../../examples/droplets.csv".into()),
                particle_radius: Some(r),
                radius: Some(0.1),
                ..Overrides::default()
            },
            "not both",
        ),
        (
            Overrides {
                smoothing_length: Some(3.0),
                ..Overrides::default()
            },
            "smoothing_length = 3: applies with particle_radius",
        ),
        (
            Overrides {
                particle_radius: Some(r),
                threshold: Some(2.0),
                ..Overrides::default()
            },
            "give surface_threshold",
        ),
    ] {
        let err = RenderJob::resolve(None, &overrides)
            .unwrap_err()
            .to_string();
        assert!(err.contains(needle), "{err}");
    }
}

/// Stages that record what the loop asks of them, and a sink that records what it is told, in
/// one log; frame 2 of the job is unreadable.
struct LoggedStages<'a> {
    job: &'a RenderJob,
    overlaps: bool,
    log: &'a Mutex<Vec<String>>,
}

impl metaray::backend::FrameStages for LoggedStages<'_> {
    type Prepared = u32;
    type InFlight = u32;
    fn overlaps(&self) -> bool {
        self.overlaps
    }
    fn prepare(
        &mut self,
        k: usize,
        _: &mut metaray::backend::JobReport,
    ) -> metaray::Result<metaray::backend::FrameInput<u32>> {
        let number = self.job.frames[k].number;
        self.log.lock().unwrap().push(format!("prepare {number}"));
        Ok(if number == 2 {
            metaray::backend::FrameInput::Unreadable(Error::InvalidParameter {
                name: "frame".into(),
                value: "2".into(),
                reason: "unreadable".into(),
            })
        } else {
            metaray::backend::FrameInput::Ready(number)
        })
    }
    fn submit(
        &mut self,
        _: usize,
        number: u32,
        next: Option<usize>,
        _: &dyn FrameSink,
        _: &mut metaray::backend::JobReport,
    ) -> metaray::Result<u32> {
        let next = next.map(|k| self.job.frames[k].number);
        self.log
            .lock()
            .unwrap()
            .push(format!("submit {number} next {next:?}"));
        Ok(number)
    }
    fn finish(
        &mut self,
        number: u32,
        _: &mut metaray::backend::JobReport,
    ) -> metaray::Result<Frame> {
        self.log.lock().unwrap().push(format!("finish {number}"));
        Ok(Frame {
            width: 1,
            height: 1,
            image: FrameImage::Shaded(vec![Vec3::ZERO]),
            rays: 1,
            counts: Default::default(),
            trace_ms: 0.0,
            layers: None,
            noisy: None,
        })
    }
}

struct LoggedSink<'a> {
    log: &'a Mutex<Vec<String>>,
}

impl FrameSink for LoggedSink<'_> {
    fn exists(&self, number: u32) -> bool {
        number == 0
    }
    fn starting(&mut self, number: u32) {
        self.log.lock().unwrap().push(format!("starting {number}"));
    }
    fn frame(&mut self, number: u32, _: Frame) -> metaray::Result<()> {
        self.log.lock().unwrap().push(format!("frame {number}"));
        Ok(())
    }
    fn skipped(&mut self, number: u32, _: &Error) {
        self.log.lock().unwrap().push(format!("skipped {number}"));
    }
}

#[test]
fn the_loop_drives_the_stages_in_order_and_overlapped_stages_one_frame_behind() {
    let job = RenderJob::resolve(
        None,
        &small(Overrides {
            frames: Some("0..5".into()),
            on_error: Some("skip".into()),
            ..Overrides::default()
        }),
    )
    .unwrap();
    let run = |overlaps: bool| {
        let log = Mutex::new(Vec::new());
        let report = metaray::backend::run_frames_with(&job, &mut LoggedSink { log: &log }, || {
            Ok(LoggedStages {
                job: &job,
                overlaps,
                log: &log,
            })
        })
        .unwrap();
        assert_eq!(report.existing, vec![0]);
        assert_eq!(report.rendered, vec![1, 3, 4]);
        assert_eq!(report.skipped.len(), 1);
        assert_eq!(report.rays, 3);
        assert_eq!(report.pipelined, overlaps);
        log.into_inner().unwrap().join(", ")
    };
    assert_eq!(
        run(false),
        "prepare 1, starting 1, submit 1 next Some(2), finish 1, frame 1, prepare 2, skipped 2, \
         prepare 3, starting 3, submit 3 next Some(4), finish 3, frame 3, \
         prepare 4, starting 4, submit 4 next None, finish 4, frame 4"
    );
    assert_eq!(
        run(true),
        "prepare 1, starting 1, submit 1 next Some(2), prepare 2, skipped 2, \
         prepare 3, starting 3, submit 3 next Some(4), finish 1, frame 1, \
         prepare 4, starting 4, submit 4 next None, finish 3, frame 3, finish 4, frame 4"
    );
}

/// The table's documented defaults of the anisotropy settings are the values the pass uses.
#[test]
fn the_anisotropy_defaults_are_the_tables() {
    use metaray::model::anisotropy::AnisotropyParams;
    let documented = |name: &str| -> f32 {
        metaray::settings::spec(name)
            .unwrap_or_else(|| panic!("no setting {name}"))
            .default
            .parse()
            .unwrap_or_else(|_| panic!("{name}'s default is not a number"))
    };
    let used = AnisotropyParams::default();
    assert_eq!(documented("aniso_max_ratio"), used.max_ratio);
    assert_eq!(
        documented("aniso_min_neighbors"),
        used.min_neighbours as f32
    );
    assert_eq!(documented("aniso_smoothing"), used.smoothing);
}

/// Where the scene's own field is what a setting leaves when it is not given, that field is the
/// table's documented default: for a demo and for a particle file.
#[test]
fn unset_scene_settings_take_the_documented_defaults() {
    let files = Overrides {
        particles: Some("../../examples/droplets.csv".into()),
        ..Overrides::default()
    };
    for given in [Overrides::default(), files] {
        let job = RenderJob::resolve(None, &given).unwrap();
        let balls = [Ball::new(Vec3::ZERO, 1.0, 1.0)];
        let mut scene = job.template_scene(&balls).unwrap();
        let mut checked = 0;
        for spec in metaray::settings::all() {
            let Some(field) = spec.scene else { continue };
            let Ok(documented) = spec.default.trim_matches('`').parse::<f32>() else {
                continue;
            };
            assert_eq!(*field(&mut scene), documented, "{}", spec.name);
            checked += 1;
        }
        assert!(
            checked >= 2,
            "only {checked} scene fields have numeric defaults"
        );
    }
}

/// Under SPH units the field is splashsurf's level set: at random points it equals the
/// brute-force Σᵢ (m/ρᵢ) W(x − xᵢ) in units of the rest field, ρᵢ summed by brute force over
/// every particle; `sph_weights = "equal"` keeps every strength 1.
#[test]
fn sph_particles_weigh_by_their_volume() {
    use metaray::kernel::Kernel;
    use metaray::random::SplitMix64;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sph.csv");
    let mut rng = SplitMix64(9);
    let mut text = String::from("x,y,z\n");
    let mut centers = Vec::new();
    // A block at rest spacing, a sparse sheet beside it and lone droplets.
    for i in 0..6 {
        for j in 0..6 {
            for k in 0..6 {
                centers.push(Vec3::new(i as f32, j as f32, k as f32) * 0.05);
            }
        }
    }
    for _ in 0..40 {
        centers.push(Vec3::new(rng.range(0.4, 0.9), 0.0, rng.range(0.0, 0.5)));
    }
    centers.push(Vec3::new(2.0, 2.0, 2.0));
    for c in &centers {
        text.push_str(&format!("{},{},{}\n", c.x, c.y, c.z));
    }
    std::fs::write(&path, text).unwrap();
    let given = |weights: Option<&str>| Overrides {
        particles: Some(path.clone()),
        particle_radius: Some(0.025),
        sph_weights: weights.map(String::from),
        ..Overrides::default()
    };
    let job = RenderJob::resolve(None, &given(None)).unwrap();
    let balls = job.balls_of(&job.frames[0], &[]).unwrap();
    let shaped = job.shaped(balls.clone()).unwrap();
    let support = 2.0 * 2.0 * 0.025;
    let rest = metaray::job::rest_field(Kernel::Cubic, support, 0.05);
    let kernel = |d2: f32| Kernel::Cubic.value(d2 / (support * support));
    let density: Vec<f32> = centers
        .iter()
        .map(|c| {
            centers
                .iter()
                .map(|o| kernel((*o - *c).length_squared()))
                .sum()
        })
        .collect();
    assert!(shaped.shapes.is_empty());
    for _ in 0..300 {
        let p = Vec3::new(
            rng.range(-0.1, 1.0),
            rng.range(-0.1, 0.35),
            rng.range(-0.1, 0.6),
        );
        let expected: f32 = centers
            .iter()
            .zip(&density)
            .map(|(c, rho)| rest / rho * kernel((p - *c).length_squared()))
            .sum();
        let got: f32 = shaped
            .balls
            .iter()
            .map(|b| b.field_at(Kernel::Cubic, p))
            .sum();
        assert!(
            (got - expected).abs() <= 1e-4 * expected.max(1.0),
            "at {p}: {got} against {expected}"
        );
    }
    // The lone droplet weighs a whole bulk particle's field; the bulk's middle about one.
    let lone = shaped.balls.last().unwrap().strength;
    assert!((lone - rest).abs() <= 1e-4 * rest, "{lone} against {rest}");
    let equal = RenderJob::resolve(None, &given(Some("equal"))).unwrap();
    let kept = equal.shaped(balls).unwrap();
    assert!(kept.balls.iter().all(|b| b.strength == 1.0));
    // Without particle_radius the choice does not apply.
    let err = RenderJob::resolve(
        None,
        &Overrides {
            particle_radius: None,
            radius: Some(0.1),
            ..given(Some("equal"))
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("applies with particle_radius"), "{err}");
}
