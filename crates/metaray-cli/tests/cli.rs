//! The `metaray` binary end to end: outputs, the summary line, and bad input (exit 2, one line,
//! no panic, no file left behind).

mod common;

use common::{assert_bad_input, mean_difference, metaray, stderr, write};
use std::path::Path;
use std::process::Command;

/// Runs `base` then `extra` in `cwd`, asserting success; returns what it printed on stderr.
fn metaray_ok(base: &[&str], extra: &[&str], cwd: &Path) -> String {
    let args: Vec<&str> = base.iter().chain(extra).copied().collect();
    let output = metaray(&args, cwd);
    assert!(output.status.success(), "{args:?}: {}", stderr(&output));
    stderr(&output)
}

#[test]
fn bad_input_exits_2_with_one_line_and_no_output() {
    let none = |_: &Path| {};
    let flag_cases: [(&[&str], &str); 26] = [
        (&["render", "--aov", "depth", "-o", "x.exr"], ".pfm"),
        (
            &["render", "--backend", "fpga", "-o", "x.png"],
            "--backend fpga",
        ),
        (
            &["render", "--frames", "5..5", "-o", "f{}.png"],
            "--frames 5..5",
        ),
        (
            &["render", "--frames", "0..x", "-o", "f{}.png"],
            "--frames 0..x",
        ),
        (&["render", "--frames", "0..3", "-o", "f.png"], "need a {}"),
        // Regression: the whole list of 4 294 967 295 frames was built (and the process aborted).
        (
            &["render", "--frames", "0..4294967295", "-o", "f{}.png"],
            "--frames 0..4294967295: 4294967295 frames; one job renders at most 1000000",
        ),
        (
            &["render", "--frames", "0..3", "--fps", "0", "-o", "f{}.png"],
            "--fps 0",
        ),
        (&["render", "-o", "f_{:04}.png"], "needs --frames"),
        (
            &["render", "--frames", "0..2", "-o", "f{:4}.png"],
            "-o f{:4}.png",
        ),
        (
            &["render", "--frames", "0..2", "--time", "1", "-o", "f{}.png"],
            "--time",
        ),
        (&["render", "--bogus", "-o", "x.png"], "--bogus"),
        (&["render"], "--output"),
        (&["render", "--width", "abc", "-o", "x.png"], "--width"),
        (&["render", "--width", "0", "-o", "x.png"], "--width 0"),
        (&["render", "--demo", "nope", "-o", "x.png"], "--demo nope"),
        (
            &["render", "--kernel", "gauss", "-o", "x.png"],
            "--kernel gauss",
        ),
        (
            &["render", "--threshold", "-1", "-o", "x.png"],
            "--threshold -1",
        ),
        (
            &["render", "--camera-pos", "1,nan,2", "-o", "x.png"],
            "--camera-pos",
        ),
        (
            &["render", "--camera-pos", "1,2", "-o", "x.png"],
            "--camera-pos",
        ),
        (
            &["render", "--aov", "albedo", "-o", "x.png"],
            "--aov albedo",
        ),
        (&["render", "--aov", "depth", "-o", "x.tif"], ".pfm or .png"),
        (&["render", "-o", "missing/x.png"], "does not exist"),
        (
            &["render", "--particles", "absent.csv", "-o", "x.png"],
            "absent.csv",
        ),
        (
            &[
                "render",
                "--up",
                "0,0,1",
                "--look-at",
                "0,0,0",
                "--camera-pos",
                "0,0,5",
                "-o",
                "x.png",
            ],
            "parallel",
        ),
        (
            &[
                "render",
                "--demo",
                "paper-3k",
                "--memory-budget",
                "0",
                "-o",
                "x.png",
            ],
            "memory budget",
        ),
        (&["render", "--particles", ".", "-o", "x.png"], "directory"),
    ];
    for (args, needle) in flag_cases {
        assert_bad_input(args, needle, none);
    }
    // Regressions of checks that came only after rendering, or named the wrong thing.
    assert_bad_input(
        &["render", "--camera-pos", "1e30,0,0", "-o", "x.png"],
        "is too far from the origin",
        none,
    );
    assert_bad_input(&["render", "-o", "out.png"], "is a folder", |d| {
        std::fs::create_dir(d.join("out.png")).unwrap()
    });
    assert_bad_input(
        &[
            "render",
            "--frames",
            "0..2",
            "-o",
            "f{}.png",
            "--video",
            "missing/m.mp4",
        ],
        "folder missing does not exist",
        none,
    );
    assert_bad_input(
        &["render", "zoom.toml", "--frames", "0..10", "-o", "z{}.png"],
        "zoom.toml: [[camera.keyframes]] = frame 5: its camera cannot be used",
        |d| {
            write(
                d,
                "zoom.toml",
                "[[camera.keyframes]]\nframe = 0\nposition = [0, 10, 40]\nlook_at = [0, 8, 0]\nfov = 40\n\
                 [[camera.keyframes]]\nframe = 9\nposition = [0, 10, 40]\nlook_at = [0, 8, 0]\nfov = 300\n",
            )
        },
    );
    assert_bad_input(
        &["render", "checks.toml", "-o", "x.png"],
        "checks.toml: [ground] colors",
        |d| {
            write(
                d,
                "checks.toml",
                "[ground]\ncolors = [[nan, 0, 0], [0, 0, 1]]\n",
            )
        },
    );
    let csv_cases = [
        ("nan.csv", "x,y,z,radius\n0,0,0,1\n1,nan,0,1\n", "nan.csv:3"),
        (
            "negative.csv",
            "x,y,z,radius\n0,0,0,-1\n",
            "negative.csv:2: radius -1",
        ),
        (
            "zero.csv",
            "x,y,z,radius\n0,0,0,0\n",
            "zero.csv:2: radius 0",
        ),
        (
            "columns.csv",
            "x,y,radius\n0,0,1\n",
            "columns.csv:1: missing column 'z'",
        ),
        (
            "short.csv",
            "x,y,z,radius\n0,0,0\n",
            "short.csv:2: expected 4 fields",
        ),
        (
            "text.csv",
            "x,y,z,radius\n0,zero,0,1\n",
            "text.csv:2: column 'y'",
        ),
        (
            "huge.csv",
            "x,y,z,radius\n0,0,0,1e30\n",
            "huge.csv:2: center",
        ),
        ("empty.csv", "", "empty.csv:1"),
    ];
    let scene_cases = [
        ("typo.toml", "[image]\nwidht = 64\n", "typo.toml:2:"),
        (
            "value.toml",
            "[camera]\n\nfov = \"wide\"\n",
            "value.toml:3:",
        ),
        (
            "both.toml",
            "[particles]\nfile = \"a.csv\"\ndemo = \"paper-1k\"\n",
            "both.toml:3:",
        ),
        ("bad.toml", "[image\n", "bad.toml:1:"),
        (
            "mirror.toml",
            "[material]\nmirror = 2\n",
            "mirror.toml: [material] mirror = 2: must be between 0 and 1",
        ),
        (
            "samples.toml",
            "[image]\nsamples = 0\n",
            "samples.toml: [image] samples = 0",
        ),
        (
            "light.toml",
            "[[lights]]\nposition = [0, 5, 0]\nintensity = [1, -1, 1]\n",
            "light.toml: [[lights]]",
        ),
    ];
    let particle_cases = [
        ("bad.ply", "ply\nformat ascii 1.0\nbogus\n", "bad.ply"),
        ("cut.vtk", "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0\n", "cut.vtk"),
        ("junk.bgeo", "Bgeo", "junk.bgeo: truncated"),
        ("none.pdb", "REMARK\nEND\n", "none.pdb"),
        (
            "empty.vtu",
            "<?xml version=\"1.0\"?><VTKFile type=\"PolyData\" version=\"0.1\"><PolyData><Piece NumberOfPoints=\"1\">\
             <Points><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\"></DataArray></Points>\
             </Piece></PolyData></VTKFile>",
            "empty.vtu",
        ),
        ("nan.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 nan 0\n", "nan.ply: not a readable PLY file: Line 8"),
        // Regression: an element without properties and a huge count grew memory without bound.
        (
            "endless.ply",
            "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nend_header\n",
            "endless.ply: the header declares 4000000000 'vertex' elements",
        ),
        // Regressions: pdbtbx panicked (exit 101) on each of these.
        (
            "unknown.cif",
            "data_x\nloop_\n_atom_site.group_PDB\n_atom_site.id\n_atom_site.type_symbol\n_atom_site.label_atom_id\n\
             _atom_site.label_comp_id\n_atom_site.label_asym_id\n_atom_site.label_seq_id\n_atom_site.Cartn_x\n\
             _atom_site.Cartn_y\n_atom_site.Cartn_z\n_atom_site.occupancy\n_atom_site.B_iso_or_equiv\n\
             ATOM 1 C CA ALA A 1 ? ? ? 1.0 0.0\n",
            "unknown.cif: not a readable PDB/mmCIF file",
        ),
        (
            "nan.pdb",
            "ATOM      1  CA  ALA A   1         nan   6.134  -6.504  1.00  0.00           C\nEND\n",
            "nan.pdb: not a readable PDB/mmCIF file",
        ),
        (
            "accent.pdb",
            "ATOM      1  C\u{c4}  ALA A   1      11.104   6.134  -6.504  1.00  0.00           C\nEND\n",
            "accent.pdb: not a readable PDB/mmCIF file",
        ),
    ];
    // pdbtbx panicked on a malformed CRYST1 too; metaray reads only the coordinate records, so
    // such a file now renders.
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "cryst.pdb",
        "CRYST1 abc\nATOM      1  CA  ALA A   1      11.104   6.134  -6.504  1.00  0.00           C\nEND\n",
    );
    metaray_ok(
        &["render", "--particles", "cryst.pdb", "-o", "x.png"],
        &["--width", "16", "--height", "12", "-q"],
        dir.path(),
    );
    assert!(dir.path().join("x.png").is_file());
    for (name, text, needle) in particle_cases {
        assert_bad_input(
            &[
                "render",
                "--particles",
                name,
                "--radius",
                "1",
                "-o",
                "x.png",
            ],
            needle,
            |d| write(d, name, text),
        );
    }
    for (name, text, needle) in scene_cases {
        assert_bad_input(&["render", name, "-o", "x.png"], needle, |d| {
            write(d, name, text)
        });
    }
    for (name, text, needle) in csv_cases {
        assert_bad_input(
            &["render", "--particles", name, "-o", "x.png"],
            needle,
            |d| write(d, name, text),
        );
    }
}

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
        if backend == "gpu" && !output.status.success() {
            assert!(std::env::var_os("METARAY_REQUIRE_GPU").is_none(), "{err}");
            assert_eq!(output.status.code(), Some(1), "{err}");
            assert!(err.contains("GPU"), "{err}");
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

#[test]
fn auto_falls_back_to_the_cpu_without_a_hardware_gpu() {
    let dir = tempfile::tempdir().unwrap();
    let output = metaray(
        &["render", "--width", "16", "--height", "12", "-o", "a.png"],
        dir.path(),
    );
    let err = stderr(&output);
    assert!(output.status.success(), "{err}");
    // Whatever this machine has, the run names the backend it used.
    assert!(err.lines().any(|l| l.starts_with("backend: ")), "{err}");
}

#[test]
fn particle_sequences_resume_and_report_bad_frames_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("sim")).unwrap();
    let frame = |k: usize| {
        format!(
            "# vtk DataFile Version 3.0\nf\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 0 {k} 0\n\
             POINT_DATA 3\nSCALARS radius float 1\nLOOKUP_TABLE default\n1 1 1\n"
        )
    };
    // Numbered 1, 2, 10: sorted numerically, not as text.
    for k in [1, 2, 10] {
        write(d, &format!("sim/fluid_{k}.vtk"), &frame(k));
    }
    let run = |extra: &[&str]| {
        let mut args = vec![
            "render",
            "--particles",
            "sim/fluid_{}.vtk",
            "--backend",
            "cpu",
            "--width",
            "32",
            "--height",
            "24",
            "-q",
            "-o",
            "out/f_{:04}.png",
        ];
        args.extend_from_slice(extra);
        metaray(&args, d)
    };
    let output = run(&[]);
    assert!(output.status.success(), "{}", stderr(&output));
    let names = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d.join("out"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(d), ["f_0001.png", "f_0002.png", "f_0010.png"]);
    assert!(stderr(&output).contains("summary: frames=3 "));

    // Resume: frames on disk are left alone, a deleted one is rendered again.
    let kept = std::fs::metadata(d.join("out/f_0001.png"))
        .unwrap()
        .modified()
        .unwrap();
    std::fs::remove_file(d.join("out/f_0002.png")).unwrap();
    let output = run(&["--skip-existing"]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("frames=1 existing=2"),
        "{}",
        stderr(&output)
    );
    assert_eq!(
        std::fs::metadata(d.join("out/f_0001.png"))
            .unwrap()
            .modified()
            .unwrap(),
        kept
    );

    // A corrupt middle frame: named; --on-error skip renders the others and exits 2.
    write(
        d,
        "sim/fluid_2.vtk",
        "# vtk DataFile Version 3.0\nf\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0\n",
    );
    std::fs::remove_dir_all(d.join("out")).unwrap();
    let output = run(&["--on-error", "skip"]);
    let err = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{err}");
    assert!(
        err.contains("fluid_2.vtk") && err.contains("1 of 3 frames skipped"),
        "{err}"
    );
    assert_eq!(names(d), ["f_0001.png", "f_0010.png"]);
    // Stopping at it keeps what was written before.
    std::fs::remove_dir_all(d.join("out")).unwrap();
    let output = run(&[]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr(&output).contains("fluid_2.vtk"));
    assert_eq!(names(d), ["f_0001.png"]);
    // --frames selects by file number; a number in the range without a file is a missing frame.
    std::fs::remove_dir_all(d.join("out")).unwrap();
    let output = run(&["--frames", "10..11"]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(names(d), ["f_0010.png"]);
    let output = run(&["--frames", "9..11", "--on-error", "skip"]);
    let err = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{err}");
    assert!(
        err.contains("frame 9: no file") && err.contains("fluid_9.vtk"),
        "{err}"
    );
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
        assert!(std::fs::metadata(d.join("clip.mp4")).unwrap().len() > 0);
    } else {
        assert_eq!(output.status.code(), Some(2), "{err}");
        assert!(err.contains("ffmpeg is not installed"), "{err}");
        assert!(!d.join("f_000.png").exists(), "nothing is rendered first");
    }
    let output = metaray(&["render", "--video", "v.mp4", "-o", "x.png"], d);
    assert_eq!(output.status.code(), Some(2));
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

/// `auto` takes a hardware GPU or the CPU, never a software adapter such as llvmpipe (which CI
/// has): the run names what rendered.
#[test]
fn backend_auto_renders_on_the_cpu_without_a_hardware_gpu() {
    let dir = tempfile::tempdir().unwrap();
    let output = metaray(
        &["render", "--width", "32", "--height", "24", "-o", "a.png"],
        dir.path(),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let err = stderr(&output);
    let line = err
        .lines()
        .find(|l| l.starts_with("backend: "))
        .unwrap_or_else(|| panic!("no backend line in {err}"));
    if line.starts_with("backend: gpu") {
        assert!(
            !line.contains(", Cpu)"),
            "auto chose a software adapter: {line}"
        );
        println!("auto rendered on a hardware GPU here: {line}");
    } else {
        assert!(line.starts_with("backend: cpu"), "{line}");
    }
}

/// A scene file's material color holds for every frame of a particle sequence, not only the
/// first (the later frames once kept their files' white).
#[test]
fn sequences_keep_the_scene_files_ball_color_on_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let balls = "x,y,z,radius\n0,1,0,2\n1.2,1.5,0,2\n";
    write(d, "f_1.csv", balls);
    write(d, "f_2.csv", balls);
    write(
        d,
        "red.toml",
        "[particles]\nfile = \"f_{}.csv\"\n[material]\ncolor = [0.9, 0.1, 0.1]\n",
    );
    let base = [
        "render",
        "red.toml",
        "--width",
        "40",
        "--height",
        "30",
        "-q",
        "--backend",
        "cpu",
    ];
    let run = |extra: &[&str]| {
        metaray_ok(&base, extra, d);
    };
    run(&["-o", "seq_{}.png"]);
    run(&["--particles", "f_2.csv", "-o", "single.png"]);
    let read = |name: &str| image::open(d.join(name)).unwrap().to_rgb8().into_raw();
    assert!(
        read("seq_2.png") == read("single.png"),
        "frame 2 lost the material color"
    );
    assert!(read("seq_1.png") == read("seq_2.png"));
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
    assert!(image::open(d.join("f_2.png")).is_ok());
}

/// A range of a sequence, rendered apart (a Slurm array task, a Dask task), frames the camera
/// from the sequence's first file as the whole run does, so the chunks do not jump.
#[test]
fn a_range_of_a_sequence_matches_the_same_frames_of_the_whole_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for n in 0..4 {
        let spread = 1.0 + n as f32;
        write(
            d,
            &format!("g_{n}.csv"),
            &format!("x,y,z,radius\n0,0,0,1.5\n{spread},0.5,0,1.5\n0,{spread},0,1.5\n"),
        );
    }
    let base = [
        "render",
        "--particles",
        "g_{}.csv",
        "--backend",
        "cpu",
        "-q",
        "--width",
        "40",
        "--height",
        "30",
    ];
    let run = |extra: &[&str]| {
        metaray_ok(&base, extra, d);
    };
    run(&["-o", "all_{}.png"]);
    run(&["--frames", "2..4", "-o", "part_{}.png"]);
    let read = |name: &str| std::fs::read(d.join(name)).unwrap();
    for n in [2, 3] {
        assert!(
            read(&format!("all_{n}.png")) == read(&format!("part_{n}.png")),
            "frame {n} of the range differs from the whole run's"
        );
    }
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
    run(&[
        "--particle-radius",
        "0.025",
        "--surface-threshold",
        "0.5",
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

/// A ParaView collection is a sequence: its datasets in timestep order are frames 0, 1, …; a
/// range of it matches the whole run's frames.
#[test]
fn paraview_collections_render_as_sequences() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("data")).unwrap();
    for (name, spread) in [("late.csv", 3.0), ("early.csv", 1.0), ("middle.csv", 2.0)] {
        write(
            &d.join("data"),
            name,
            &format!("x,y,z,radius\n0,0,0,1.5\n{spread},0.5,0,1.5\n"),
        );
    }
    write(
        d,
        "run.pvd",
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n\
         <DataSet timestep=\"0.2\" part=\"0\" file=\"data/late.csv\"/>\n\
         <DataSet timestep=\"0\" part=\"0\" file=\"data/early.csv\"/>\n\
         <DataSet timestep=\"0.1\" part=\"0\" file=\"data/middle.csv\"/>\n</Collection>\n</VTKFile>\n",
    );
    let base = [
        "render",
        "--particles",
        "run.pvd",
        "--backend",
        "cpu",
        "--width",
        "40",
        "--height",
        "30",
    ];
    let run = |extra: &[&str]| metaray_ok(&base, extra, d);
    assert!(run(&["-o", "all_{}.png"]).contains("summary: frames=3 "));
    run(&["--frames", "1..2", "-o", "part_{}.png"]);
    let read = |name: &str| std::fs::read(d.join(name)).unwrap();
    assert!(read("all_1.png") == read("part_1.png"));
    assert!(
        read("all_0.png") != read("all_2.png"),
        "the frames did not follow the files"
    );
    // Frame 0 is the earliest timestep's file.
    let output = metaray(
        &[
            "render",
            "--particles",
            "data/early.csv",
            "--backend",
            "cpu",
            "--width",
            "40",
            "--height",
            "30",
            "-o",
            "early.png",
        ],
        d,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let single = image::open(d.join("early.png")).unwrap().to_rgb8();
    let first = image::open(d.join("all_0.png")).unwrap().to_rgb8();
    assert!(single == first, "frame 0 is not the earliest dataset");
}

/// Decompression bombs run under a 1 GiB address-space limit (`ulimit -v`): each is refused
/// with exit 2 and one line naming the file, long before memory runs out.
#[test]
fn decompression_bombs_are_refused_under_a_memory_limit() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let gz = |bytes: &[u8]| {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        e.write_all(bytes).unwrap();
        e.finish().unwrap()
    };
    // A BGEO of two points followed by 1.5 GB of zeros (written in pieces: gzip members
    // concatenate), and a PDB of one atom and 1.5 GB of blanks.
    let two = metaray::particles::Particles {
        positions: vec![glam::Vec3::ZERO, glam::Vec3::X],
        attributes: vec![],
        default_radius_scale: 1.0,
    };
    let zeros = gz(&vec![0u8; 100 << 20]);
    let mut bgeo = gz(&metaray::particles::bgeo::write(&two));
    let blanks = gz(&vec![b' '; 100 << 20]);
    let mut pdb =
        gz(b"ATOM      1  N   GLY A   1      11.104   6.134  -6.504  1.00  0.00           N\n");
    for _ in 0..15 {
        bgeo.extend_from_slice(&zeros);
        pdb.extend_from_slice(&blanks);
    }
    std::fs::write(dir.path().join("bomb.bgeo.gz"), &bgeo).unwrap();
    std::fs::write(dir.path().join("bomb.pdb.gz"), &pdb).unwrap();
    for file in ["bomb.bgeo.gz", "bomb.pdb.gz"] {
        let script = format!(
            "ulimit -v 1048576; exec '{}' render --particles {file} --radius 0.5 -q -o out.png",
            env!("CARGO_BIN_EXE_metaray")
        );
        let output = Command::new("sh")
            .args(["-c", &script])
            .current_dir(dir.path())
            .output()
            .unwrap();
        let err = stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{file}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{file}: {err}");
        assert!(
            err.contains(file) && err.contains("decompresses to more than"),
            "{file}: {err}"
        );
        assert!(!dir.path().join("out.png").exists());
    }
}

/// A LAMMPS dump of several timesteps is a trajectory: one frame per timestep, `--frames`
/// picks among them, and frame 0 is the first timestep as a file of its own renders it.
#[test]
fn multi_timestep_dumps_render_as_trajectories() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let step = |t: u32, spread: f32| {
        format!(
            "ITEM: TIMESTEP\n{t}\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n-5 5\n-5 5\n-5 5\n\
             ITEM: ATOMS id type x y z\n1 1 0 0 0\n2 1 {spread} 0.5 0\n"
        )
    };
    let all: String = [(0, 1.0), (100, 2.0), (200, 3.0)]
        .iter()
        .map(|&(t, s)| step(t, s))
        .collect();
    write(d, "melt.lammpstrj", &all);
    write(d, "first.lammpstrj", &step(0, 1.0));
    let base = |file: &str| -> Vec<String> {
        [
            "render",
            "--particles",
            file,
            "--radius",
            "1.5",
            "--backend",
            "cpu",
            "--width",
            "40",
            "--height",
            "30",
        ]
        .map(String::from)
        .to_vec()
    };
    let run = |file: &str, extra: &[&str]| {
        let args = base(file);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        metaray_ok(&args, extra, d)
    };
    assert!(run("melt.lammpstrj", &["-o", "all_{}.png"]).contains("summary: frames=3 "));
    run("melt.lammpstrj", &["--frames", "1..2", "-o", "part_{}.png"]);
    run("first.lammpstrj", &["-o", "first.png"]);
    let read = |name: &str| std::fs::read(d.join(name)).unwrap();
    assert!(read("all_1.png") == read("part_1.png"));
    assert!(!d.join("part_2.png").exists() && !d.join("part_0.png").exists());
    assert!(
        read("all_0.png") != read("all_2.png"),
        "frames did not follow the timesteps"
    );
    let single = image::open(d.join("first.png")).unwrap().to_rgb8();
    let first = image::open(d.join("all_0.png")).unwrap().to_rgb8();
    assert!(single == first, "frame 0 is not the first timestep");
    // A range past the timesteps names how many there are.
    assert_bad_input(
        &[
            "render",
            "--particles",
            "melt.lammpstrj",
            "--radius",
            "1.5",
            "--frames",
            "5..9",
            "-o",
            "f_{}.png",
        ],
        "has 3 frames",
        |p| write(p, "melt.lammpstrj", &all),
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

/// `--build gpu` builds each frame's BVH on the GPU backend's device (llvmpipe here): the same
/// picture as the CPU's tree, `build=gpu` in the summary; with the CPU backend it is bad input.
#[test]
fn the_bvh_built_on_the_device_draws_the_same_picture() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = [
        "render",
        "--backend",
        "gpu",
        "--demo",
        "paper-1k",
        "--width",
        "64",
        "--height",
        "48",
    ];
    let mut summaries = Vec::new();
    for build in ["cpu", "gpu"] {
        let output = metaray(
            &[
                &base[..],
                &["--build", build, "-q", "-o", &format!("{build}.png")],
            ]
            .concat(),
            d,
        );
        if !output.status.success() && std::env::var_os("METARAY_REQUIRE_GPU").is_none() {
            eprintln!("skipped: {}", stderr(&output));
            return;
        }
        assert!(output.status.success(), "{}", stderr(&output));
        summaries.push(stderr(&output));
    }
    assert!(summaries[0].contains(" build=cpu "), "{}", summaries[0]);
    assert!(summaries[1].contains(" build=gpu "), "{}", summaries[1]);
    let difference = mean_difference(&d.join("cpu.png"), &d.join("gpu.png"));
    assert!(difference <= 1.0, "mean difference {difference}");
    let refused = metaray(
        &[
            "render",
            "--backend",
            "cpu",
            "--build",
            "gpu",
            "-o",
            "x.png",
        ],
        d,
    );
    assert_eq!(refused.status.code(), Some(2));
    let text = stderr(&refused);
    assert_eq!(text.lines().count(), 1, "{text}");
    assert!(
        text.contains("--build gpu: builds on the GPU backend's device"),
        "{text}"
    );
    assert!(!d.join("x.png").exists());
}
