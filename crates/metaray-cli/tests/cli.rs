//! The `metaray` binary end to end: outputs, the summary line, and bad input (exit 2, one line,
//! no panic, no file left behind).

mod common;

use common::{assert_bad_input, metaray, metaray_ok, stderr, write};
use std::path::Path;
use std::process::Command;

#[test]
fn renders_demo_csv_and_aovs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let output = metaray(
        &[
            "render", "--width", "64", "--height", "48", "-o", "demo.png",
        ],
        d,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let err = stderr(&output);
    let summary = err.lines().last().unwrap();
    for key in [
        "summary: balls=1000 ",
        "nodes=",
        "depth=",
        "build_ms=",
        "trace_ms=",
        "rays=",
        "mrays_per_s=",
    ] {
        assert!(summary.contains(key), "{summary}");
    }
    let image = image::open(d.join("demo.png")).unwrap().to_rgb8();
    assert_eq!(image.dimensions(), (64, 48));

    write(
        d,
        "two.csv",
        "x,y,z,radius,strength,r,g,b\n0,1,0,2,1,1,0,0\n1.2,1.5,0,2,1,0,0,1\n",
    );
    for (aov, file) in [
        ("mask", "m.png"),
        ("normal", "n.png"),
        ("depth", "d.pfm"),
        ("depth", "d.png"),
    ] {
        let output = metaray(
            &[
                "render",
                "--particles",
                "two.csv",
                "--width",
                "40",
                "--height",
                "30",
                "--aov",
                aov,
                "-q",
                "-o",
                file,
            ],
            d,
        );
        assert!(output.status.success(), "{aov}: {}", stderr(&output));
        assert_eq!(
            stderr(&output).lines().count(),
            1,
            "--quiet prints only the summary"
        );
    }
    let mask = image::open(d.join("m.png")).unwrap().to_luma8();
    let hits = mask.pixels().filter(|p| p.0[0] == 255).count();
    assert!(hits > 50 && hits < 40 * 30, "mask has {hits} hit pixels");
    assert!(mask.pixels().all(|p| p.0[0] == 0 || p.0[0] == 255));
    let (w, h, depth) = metaray::image::read_pfm(&d.join("d.pfm")).unwrap();
    assert_eq!((w, h), (40, 30));
    assert_eq!(depth.iter().filter(|v| v.is_finite()).count(), hits);
    // The PNG of the depth: misses black, the nearest hit white, farther hits darker.
    let shown = image::open(d.join("d.png")).unwrap().to_luma16();
    let levels: Vec<u16> = shown.pixels().map(|p| p.0[0]).collect();
    assert_eq!(levels.iter().filter(|&&l| l != 0).count(), hits);
    assert_eq!(levels.iter().max(), Some(&65535));
    let nearest = depth.iter().copied().fold(f32::INFINITY, f32::min);
    for (level, t) in levels.iter().zip(&depth) {
        if t.is_finite() {
            assert_eq!(*level == 65535, *t == nearest, "{level} at depth {t}");
            assert!(*level >= 4096);
        }
    }
    // A camera inside a blob sees its inner wall: every primary ray exits the surface.
    let inside = [
        "render",
        "--particles",
        "two.csv",
        "--camera-pos",
        "0,1,0",
        "--look-at",
        "1,1,0",
        "--width",
        "16",
        "--height",
        "12",
        "-q",
    ];
    let output = metaray(
        &[&inside[..], &["--aov", "mask", "-o", "in.png"]].concat(),
        d,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let mask = image::open(d.join("in.png")).unwrap().to_luma8();
    assert!(
        mask.pixels().all(|p| p.0[0] == 255),
        "some rays from inside found no exit"
    );
    assert!(
        metaray(&[&inside[..], &["-o", "in_shaded.png"]].concat(), d)
            .status
            .success()
    );
    // A frame with no particles (header only) is an empty scene, not an error.
    write(d, "none.csv", "x,y,z,radius\n");
    let output = metaray(
        &[
            "render",
            "--particles",
            "none.csv",
            "--width",
            "16",
            "--height",
            "12",
            "-q",
            "-o",
            "e.png",
        ],
        d,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    // Shaded with every effect on, and a different kernel.
    let output = metaray(
        &[
            "render",
            "--particles",
            "two.csv",
            "--width",
            "40",
            "--height",
            "30",
            "--spp",
            "4",
            "--transparency",
            "0.5",
            "--kernel",
            "wyvill",
            "--light",
            "5,10,5",
            "--no-ground",
            "--background",
            "0,0,0",
            "-q",
            "-o",
            "s.png",
        ],
        d,
    );
    assert!(output.status.success(), "{}", stderr(&output));
}

#[test]
fn renders_the_committed_examples() {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let dir = tempfile::tempdir().unwrap();
    for entry in std::fs::read_dir(&examples).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        if ![
            ".csv",
            ".ply",
            ".vtk",
            ".bgeo.gz",
            ".pdb",
            ".lammpstrj",
            ".xyz",
        ]
        .iter()
        .any(|e| name.ends_with(e))
        {
            continue;
        }
        let file = path.to_str().unwrap();
        let output = metaray(
            &[
                "render",
                "--particles",
                file,
                // Used only by the files that carry no radius (the BGEO splash).
                "--radius",
                "0.25",
                "--width",
                "64",
                "--height",
                "48",
                "--aov",
                "mask",
                "-q",
                "-o",
                "m.png",
            ],
            dir.path(),
        );
        assert!(output.status.success(), "{file}: {}", stderr(&output));
        let mask = image::open(dir.path().join("m.png")).unwrap().to_luma8();
        let hits = mask.pixels().filter(|p| p.0[0] == 255).count();
        assert!(
            hits > 64 * 48 / 20,
            "{file}: the framed blobs cover only {hits} pixels"
        );
    }
}

#[test]
fn demo_time_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for name in ["a.png", "b.png"] {
        let output = metaray(
            &[
                "render", "--time", "2.5", "--width", "48", "--height", "36", "-q", "-o", name,
            ],
            d,
        );
        assert!(output.status.success(), "{}", stderr(&output));
    }
    let output = metaray(
        &[
            "render", "--time", "3.5", "--width", "48", "--height", "36", "-q", "-o", "c.png",
        ],
        d,
    );
    assert!(output.status.success());
    let read = |n: &str| std::fs::read(d.join(n)).unwrap();
    assert_eq!(read("a.png"), read("b.png"));
    assert_ne!(read("a.png"), read("c.png"));
}

#[test]
fn exr_output_holds_color_depth_and_normal_channels() {
    let dir = tempfile::tempdir().unwrap();
    let output = metaray(
        &[
            "render",
            "--backend",
            "cpu",
            "--width",
            "40",
            "--height",
            "30",
            "-q",
            "-o",
            "f.exr",
        ],
        dir.path(),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let channels = metaray::image::read_exr_channels(&dir.path().join("f.exr")).unwrap();
    let names: Vec<&str> = channels.iter().map(|(n, _)| n.as_str()).collect();
    for name in ["R", "G", "B", "A", "Z", "N.X", "N.Y", "N.Z"] {
        assert!(names.contains(&name), "{names:?}");
    }
    let get = |name: &str| &channels.iter().find(|(n, _)| n == name).unwrap().1;
    assert_eq!(get("R").len(), 40 * 30);
    let z = get("Z");
    let hits: Vec<usize> = (0..z.len()).filter(|&i| z[i].is_finite()).collect();
    assert!(
        !hits.is_empty() && hits.len() < z.len(),
        "the demo covers part of the frame"
    );
    for &i in &hits {
        let n = [get("N.X")[i], get("N.Y")[i], get("N.Z")[i]];
        let length = n.iter().map(|c| c * c).sum::<f32>().sqrt();
        assert!((length - 1.0).abs() < 1e-3, "normal {n:?} at {i}");
    }
    assert!(get("R").iter().all(|v| v.is_finite() && *v >= 0.0));
    assert!(get("A").iter().all(|v| *v == 1.0));
}

#[test]
fn video_goes_through_ffmpeg_or_says_it_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let has_ffmpeg = Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    let args = [
        "render",
        "--frames",
        "0..3",
        "--backend",
        "cpu",
        "--width",
        "32",
        "--height",
        "24",
        "-q",
        "--video",
        "clip.mp4",
        "-o",
        "f_{:03}.png",
    ];
    let output = metaray(&args, d);
    let err = stderr(&output);
    if has_ffmpeg {
        assert!(output.status.success(), "{err}");
        // The video holds the three frames at the image's size.
        let probe = Command::new("ffprobe")
            .args([
                "-v",
                "error",
                "-count_frames",
                "-select_streams",
                "v:0",
                "-show_entries",
                "stream=width,height,nb_read_frames",
                "-of",
                "csv=p=0",
                "clip.mp4",
            ])
            .current_dir(d)
            .output()
            .expect("ffprobe comes with ffmpeg");
        let shown = String::from_utf8_lossy(&probe.stdout);
        assert_eq!(shown.trim(), "32,24,3", "{}", stderr(&probe));
        assert!(!d.join("clip.frames.txt").exists());
    } else {
        assert_eq!(output.status.code(), Some(2), "{err}");
        assert!(err.contains("ffmpeg is not installed"), "{err}");
        assert!(!d.join("f_000.png").exists(), "nothing is rendered first");
    }
    let output = metaray(&["render", "--video", "v.mp4", "-o", "x.png"], d);
    assert_eq!(output.status.code(), Some(2));
    let err = stderr(&output);
    assert!(err.contains("--video"), "the error names the flag: {err}");
    assert!(!d.join("x.png").exists() && !d.join("v.mp4").exists());
}

#[test]
fn renders_the_committed_scene_files_with_flags_on_top() {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let dir = tempfile::tempdir().unwrap();
    let mut scenes = 0;
    for entry in std::fs::read_dir(&examples).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        scenes += 1;
        let text = std::fs::read_to_string(&path).unwrap();
        let animated = text.contains("frames =");
        let out = if animated { "s_{:02}.png" } else { "s.png" };
        // Flags override the file: a small image, one sample, the CPU.
        let output = metaray(
            &[
                "render",
                path.to_str().unwrap(),
                "--backend",
                "cpu",
                "--width",
                "48",
                "--height",
                "36",
                "--spp",
                "1",
                "-q",
                "-o",
                out,
            ],
            dir.path(),
        );
        assert!(
            output.status.success(),
            "{}: {}",
            path.display(),
            stderr(&output)
        );
        let first = if animated { "s_00.png" } else { "s.png" };
        let image = image::open(dir.path().join(first)).unwrap().to_rgb8();
        assert_eq!(image.dimensions(), (48, 36), "{}", path.display());
        if animated {
            // Keyframes move the camera: the frames differ.
            assert_ne!(
                std::fs::read(dir.path().join("s_00.png")).unwrap(),
                std::fs::read(dir.path().join("s_02.png")).unwrap()
            );
        }
        for f in std::fs::read_dir(dir.path()).unwrap() {
            std::fs::remove_file(f.unwrap().path()).unwrap();
        }
    }
    assert!(scenes >= 3);
}

#[test]
fn stats_adds_the_honest_counts_to_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let output = metaray(
        &[
            "render", "--width", "48", "--height", "36", "--stats", "-o", "s.png",
        ],
        d,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let err = stderr(&output);
    let summary = err.lines().last().unwrap();
    let count = |key: &str| -> u64 {
        summary
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(key))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{key} missing in {summary}"))
    };
    let rays = count("rays=");
    assert!(count("leaf_visits=") > rays / 10, "{summary}");
    assert!(count("ray_ball_pairs=") > rays / 10, "{summary}");
    assert!(
        err.contains("backend: cpu"),
        "--stats renders on the CPU: {err}"
    );
    let none = |_: &Path| {};
    assert_bad_input(
        &["render", "--stats", "--backend", "gpu", "-o", "x.png"],
        "--stats",
        none,
    );
    assert_bad_input(
        &["render", "--stats", "--frames", "0..2", "-o", "f{}.png"],
        "--stats",
        none,
    );
}

#[test]
fn bench_refuses_unknown_workloads() {
    assert_bad_input(
        &["bench", "--workloads", "fluid-20k,gas-1k"],
        "--workloads gas-1k",
        |_: &Path| {},
    );
}

/// A SPlisHSPlasH frame in splashsurf's units: `--particle-radius` is the same picture as the
/// support, kernel and threshold it stands for, and a file without radii suggests it.
#[test]
fn sph_flags_render_a_splishsplash_frame_as_its_units_say() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/ParticleData_Fluid_50.bgeo");
    let file = file.to_str().unwrap();
    let common = [
        "render",
        "--particles",
        file,
        "--backend",
        "cpu",
        "-q",
        "--width",
        "64",
        "--height",
        "48",
    ];
    let run = |extra: &[&str]| {
        metaray_ok(&common, extra, d);
    };
    // (Equal weights: the plain flags below have no SPH volumes; tests/sph_surface.rs checks
    // those.)
    run(&[
        "--particle-radius",
        "0.025",
        "--surface-threshold",
        "0.5",
        "--sph-weights",
        "equal",
        "-o",
        "sph.png",
    ]);
    let threshold = 0.5 * metaray::job::rest_field(metaray::kernel::Kernel::Cubic, 0.1, 0.05);
    let threshold = threshold.to_string();
    run(&[
        "--radius",
        "0.1",
        "--kernel",
        "cubic",
        "--threshold",
        &threshold,
        "-o",
        "plain.png",
    ]);
    let read = |name: &str| std::fs::read(d.join(name)).unwrap();
    assert!(
        read("sph.png") == read("plain.png"),
        "--particle-radius is not the support it stands for"
    );
    let mut args = common.to_vec();
    args.extend_from_slice(&["-o", "none.png"]);
    let output = metaray(&args, d);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr(&output).contains("--particle-radius R"),
        "{}",
        stderr(&output)
    );
}

/// `--version` names the workspace's version and, built from a checkout, its commit.
#[test]
fn version_names_the_release_and_the_commit() {
    let dir = tempfile::tempdir().unwrap();
    let output = metaray(&["--version"], dir.path());
    assert!(output.status.success());
    let printed = String::from_utf8_lossy(&output.stdout).trim().to_string();
    let expected = format!("metaray {}", env!("CARGO_PKG_VERSION"));
    assert!(printed.starts_with(&expected), "{printed}");
    let head = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output();
    if let Some(head) = head.ok().filter(|h| h.status.success()) {
        let commit = String::from_utf8_lossy(&head.stdout).trim().to_string();
        assert_eq!(printed, format!("{expected} (git {commit})"));
    }
}
