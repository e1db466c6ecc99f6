//! Demo animations end to end: numbered frames on both backends, each the single frame at its
//! time, EXR layers and --skip-existing.

mod common;

use common::{mean_difference, metaray, metaray_ok, no_gpu_adapter, stderr, write};

#[test]
fn animations_write_numbered_frames_on_both_backends() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // --backend gpu needs an adapter; scripts/test.sh installs Mesa's software one, and without
    // any adapter the run must fail with one clear line (exit 1), never a panic.
    for (backend, prefix) in [("cpu", "c"), ("gpu", "g")] {
        let pattern = format!("{prefix}_{{:03}}.png");
        let pattern = if backend == "cpu" {
            // A sequence's (missing) folder is created.
            format!("seq/{pattern}")
        } else {
            pattern
        };
        let prefix = if backend == "cpu" { "seq/c" } else { prefix };
        let output = metaray(
            &[
                "render",
                "--frames",
                "3..9:3",
                "--backend",
                backend,
                "--width",
                "32",
                "--height",
                "24",
                "--spp",
                "1",
                "-o",
                &pattern,
            ],
            d,
        );
        let err = stderr(&output);
        if backend == "gpu" && !output.status.success() && no_gpu_adapter(&err) {
            assert_eq!(output.status.code(), Some(1), "{err}");
            continue;
        }
        assert!(output.status.success(), "{backend}: {err}");
        let summary = err.lines().last().unwrap();
        for key in [
            "summary: frames=2 ",
            "fps=",
            "animate_ms=",
            "build_ms=",
            "upload_ms=",
            "trace_ms=",
            "readback_ms=",
        ] {
            assert!(summary.contains(key), "{summary}");
        }
        assert!(err.contains(&format!("backend: {backend}")), "{err}");
        for n in ["003", "006"] {
            let image = image::open(d.join(format!("{prefix}_{n}.png")))
                .unwrap()
                .to_rgb8();
            assert_eq!(image.dimensions(), (32, 24));
        }
        assert!(!d.join(format!("{prefix}_009.png")).exists());
    }
    // The two backends draw the same frames (within the parity tolerance of the GPU tests).
    if d.join("g_003.png").exists() {
        assert!(
            mean_difference(&d.join("seq/c_003.png"), &d.join("g_003.png")) <= 1.0,
            "cpu and gpu frames differ"
        );
    }
    // Pipelined and sequential GPU runs write the same files.
    if d.join("g_003.png").exists() {
        let output = metaray(
            &[
                "render",
                "--frames",
                "3..4",
                "--backend",
                "gpu",
                "--no-pipeline",
                "--width",
                "32",
                "--height",
                "24",
                "-q",
                "-o",
                "s_{:03}.png",
            ],
            d,
        );
        assert!(output.status.success(), "{}", stderr(&output));
        assert_eq!(
            std::fs::read(d.join("s_003.png")).unwrap(),
            std::fs::read(d.join("g_003.png")).unwrap()
        );
    }
}

/// Frame n of `--frames` is the single frame at the same time with the same flags, bit for bit
/// on the CPU, for every flag and scene-file section that shapes a demo frame; and each of them
/// is shown to change the image.
#[test]
fn animation_frames_equal_single_frames_for_every_flag() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        d,
        "material.toml",
        "[particles]\ndemo = \"paper-1k\"\n[material]\ncolor = [0.9, 0.2, 0.1]\nspecular = 0.1\nshininess = 5\nambient = 0.3\n",
    );
    write(
        d,
        "environment.toml",
        "ground = false\n[particles]\ndemo = \"paper-1k\"\n[environment]\nhorizon = [0.1, 0.9, 0.1]\nzenith = [0.9, 0.1, 0.9]\n",
    );
    write(
        d,
        "ground.toml",
        "[particles]\ndemo = \"paper-1k\"\n[ground]\nheight = 2.0\ncheck_size = 0.5\ncolors = [[1, 0, 0], [0, 0, 1]]\nmirror = 0.4\n",
    );
    write(
        d,
        "lights.toml",
        "[particles]\ndemo = \"paper-1k\"\n[[lights]]\nposition = [10, 20, 10]\nintensity = [1.5, 0.2, 0.2]\n",
    );
    write(
        d,
        "keyframes.toml",
        "[particles]\ndemo = \"paper-1k\"\n[[camera.keyframes]]\nframe = 0\nposition = [0, 14, 40]\nlook_at = [0, 8, 0]\n[[camera.keyframes]]\nframe = 4\nposition = [40, 18, 0]\nlook_at = [0, 8, 0]\nfov = 30\n",
    );
    let cases: &[&[&str]] = &[
        &[],
        &["--kernel", "wyvill"],
        &["--threshold", "0.3"],
        &["--light", "5,30,10"],
        &["--light", "5,30,10", "--light=-20,10,0"],
        &["--mirror", "0.8"],
        &["--transparency", "0.6", "--ior", "1.3"],
        &["--ground", "3"],
        &["--no-ground"],
        &["--background", "1,0,0"],
        &["--camera-pos", "0,10,30", "--look-at", "0,5,0"],
        &["--up", "1,1,0"],
        &["--fov", "25"],
        &["--spp", "2"],
        &["--max-depth", "0"],
        &["--leaf-size", "3"],
        &["--aov", "mask"],
        &["--aov", "normal"],
        &["material.toml"],
        &["environment.toml"],
        &["ground.toml"],
        &["lights.toml"],
        &["keyframes.toml"],
    ];
    let render = |extra: &[&str], animated: bool, name: &str| -> Vec<u8> {
        let mut args: Vec<&str> = vec![
            "render",
            "--backend",
            "cpu",
            "-q",
            "--width",
            "48",
            "--height",
            "36",
            "--fps",
            "1",
        ];
        args.extend_from_slice(extra);
        let file = if animated {
            format!("{name}_{{}}.png")
        } else {
            format!("{name}.png")
        };
        if animated {
            args.extend_from_slice(&["--frames", "2..3"]);
        } else {
            args.extend_from_slice(&["--time", "2"]);
        }
        args.extend_from_slice(&["-o", &file]);
        let output = metaray(&args, d);
        assert!(output.status.success(), "{args:?}: {}", stderr(&output));
        let written = if animated {
            format!("{name}_2.png")
        } else {
            file
        };
        image::open(d.join(written)).unwrap().to_rgba8().into_raw()
    };
    let baseline = render(&[], false, "baseline");
    for (k, extra) in cases.iter().enumerate() {
        let single = render(extra, false, &format!("single{k}"));
        let frame = render(extra, true, &format!("anim{k}"));
        assert!(
            single == frame,
            "{extra:?}: frame 2 of --frames differs from --time 2"
        );
        if !extra.is_empty() && !extra.contains(&"--leaf-size") {
            assert!(single != baseline, "{extra:?} does not change the image");
        }
    }
}

/// Demo animations write OpenEXR too (color, depth and normal layers), and frame n equals the
/// single frame at the same time, byte for byte on the CPU.
#[test]
fn animations_write_exr_equal_to_single_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let common = [
        "render",
        "--backend",
        "cpu",
        "-q",
        "--width",
        "40",
        "--height",
        "30",
        "--fps",
        "1",
    ];
    let run = |extra: &[&str]| {
        metaray_ok(&common, extra, d);
    };
    run(&["--frames", "1..3", "-o", "anim_{}.exr"]);
    run(&["--time", "2", "-o", "single.exr"]);
    let anim = std::fs::read(d.join("anim_2.exr")).unwrap();
    assert!(
        anim == std::fs::read(d.join("single.exr")).unwrap(),
        "frame 2 differs"
    );
    assert!(
        anim != std::fs::read(d.join("anim_1.exr")).unwrap(),
        "the demo did not move"
    );
    let text = String::from_utf8_lossy(&anim);
    for channel in ["Z", "N.X", "N.Y", "N.Z"] {
        assert!(text.contains(channel), "no {channel} channel");
    }
}

/// `--skip-existing` holds for demo animations as for sequences: frames on disk stay untouched
/// and are not rendered again.
#[test]
fn animations_skip_existing_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = |frames: &str| {
        let args = [
            "render",
            "--backend",
            "cpu",
            "--width",
            "32",
            "--height",
            "24",
            "--frames",
            frames,
            "--skip-existing",
            "-o",
            "f_{}.png",
        ];
        let output = metaray(&args, d);
        assert!(output.status.success(), "{}", stderr(&output));
        stderr(&output)
    };
    run("0..2");
    // A whole image of its own in place of frame 1: kept as done (an empty or truncated one is
    // rendered again: tests/hostile.rs).
    image::RgbImage::new(2, 2).save(d.join("f_1.png")).unwrap();
    let kept = std::fs::read(d.join("f_1.png")).unwrap();
    let err = run("0..3");
    assert!(err.contains("summary: frames=1 existing=2"), "{err}");
    assert_eq!(std::fs::read(d.join("f_1.png")).unwrap(), kept);
    // The frame rendered after the kept ones is the one a run of it alone makes.
    let alone = tempfile::tempdir().unwrap();
    let output = metaray(
        &[
            "render",
            "--backend",
            "cpu",
            "--width",
            "32",
            "--height",
            "24",
            "--frames",
            "2..3",
            "-o",
            "f_{}.png",
        ],
        alone.path(),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(
        std::fs::read(d.join("f_2.png")).unwrap(),
        std::fs::read(alone.path().join("f_2.png")).unwrap()
    );
}
