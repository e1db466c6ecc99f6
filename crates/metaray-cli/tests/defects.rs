//! Reproducers of the defects found by trying metaray as a careless or hostile user would: each
//! behaves as the issue that reported it says, with exit code 2 and one line naming the flag or
//! the file where the input is bad.

mod common;
use common::{assert_bad_input, metaray, stderr, write};
use std::path::Path;

fn none(_: &Path) {}

const TINY: [&str; 4] = ["--width", "8", "--height", "8"];

/// A vector whose first number is negative is a value, not an unknown flag.
#[test]
fn negative_vectors_are_values_of_their_flag() {
    let dir = tempfile::tempdir().unwrap();
    for flags in [
        &[
            "--camera-pos",
            "-3,2,5",
            "--look-at",
            "0,0,0",
            "--up",
            "-0,1,0",
        ][..],
        &["--light", "-5,30,10", "--background", "0,0,0"][..],
        &["--integrator", "path", "--sphere-light", "-3,8,0,1,5,5,5"][..],
    ] {
        let mut args = vec!["render", "-o", "a.png"];
        args.extend(TINY);
        args.extend(flags);
        let output = metaray(&args, dir.path());
        assert!(output.status.success(), "{flags:?}: {}", stderr(&output));
    }
    let mut args = vec!["render", "-o", "a.png", "--integrator", "path"];
    args.extend(["--material", "glass", "--absorption", "-1,0,0"]);
    assert_bad_input(&args, "'-1,0,0' for '--absorption", none);
    assert_bad_input(
        &["render", "-o", "a.png", "--background", "-1,0,0"],
        "'-1,0,0' for '--background",
        none,
    );
}

/// A pattern that numbers the folder makes each frame's folder, not only the first one's.
#[test]
fn every_frame_gets_the_folder_its_pattern_names() {
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec!["render", "--frames", "0..2", "-o", "run_{:02}/frame.png"];
    args.extend(TINY);
    let output = metaray(&args, dir.path());
    assert!(output.status.success(), "{}", stderr(&output));
    for k in 0..2 {
        let frame = dir.path().join(format!("run_{k:02}/frame.png"));
        assert!(frame.is_file(), "{} is missing", frame.display());
    }
}

/// An environment map's file and declared size count against the memory budget before anything
/// is decoded: a tiny header claiming 100 000 × 100 000 texels, an 8 GB sparse file, a big EXR
/// data window.
#[test]
fn environment_maps_are_read_within_the_memory_budget() {
    let path_tracer = [
        "render",
        "-o",
        "a.png",
        "--integrator",
        "path",
        "--memory-budget",
        "100",
        "--environment",
    ];
    let with = |map: &'static str| {
        let mut args = path_tracer.to_vec();
        args.push(map);
        args.extend(TINY);
        args
    };
    let header = "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 100000 +X 100000\n";
    assert_bad_input(&with("huge.hdr"), "declares 100000×100000 texels", |dir| {
        write(dir, "huge.hdr", &format!("{header}\u{1}\u{2}\u{3}\u{4}"));
    });
    assert_bad_input(&with("sparse.hdr"), "more than the memory budget", |dir| {
        write(dir, "sparse.hdr", "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n");
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(dir.join("sparse.hdr"))
            .unwrap();
        file.set_len(8 << 30).unwrap();
    });
    // A real EXR whose data window is then widened to 100 000 × 100 000.
    let dir = tempfile::tempdir().unwrap();
    let mut render = vec!["render", "-o", "small.exr"];
    render.extend(TINY);
    assert!(metaray(&render, dir.path()).status.success());
    let mut bytes = std::fs::read(dir.path().join("small.exr")).unwrap();
    let at = bytes
        .windows(b"dataWindow\0box2i\0".len())
        .position(|w| w == b"dataWindow\0box2i\0")
        .expect("an EXR header has a data window")
        + b"dataWindow\0box2i\0".len()
        + 4;
    for (k, v) in [0i32, 0, 99_999, 99_999].into_iter().enumerate() {
        bytes[at + 4 * k..at + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
    assert_bad_input(&with("wide.exr"), "declares 100000×100000 texels", |dir| {
        std::fs::write(dir.join("wide.exr"), &bytes).unwrap();
    });
}

/// A neighbourhood radius too small for the grid is refused naming its flag (it looped forever).
#[test]
fn a_vanishing_neighbourhood_radius_is_refused() {
    let droplets = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/droplets.csv");
    for radius in ["1e-45", "1e-19"] {
        assert_bad_input(
            &[
                "render",
                "--particles",
                droplets,
                "--anisotropic",
                "--aniso-radius",
                radius,
                "-o",
                "a.png",
            ],
            "--aniso-radius",
            none,
        );
    }
}

/// A Whitted ray tree that doubles each bounce is refused with an estimate when no bailout
/// prunes it (it traced 19.7 M rays in 29 s at 32×24); the default bailout bounds it.
#[test]
fn an_unbounded_whitted_ray_tree_is_refused_with_an_estimate() {
    let glass = [
        "render",
        "-o",
        "a.png",
        "--width",
        "32",
        "--height",
        "24",
        "--transparency",
        "0.9",
        "--mirror",
        "0.9",
        "--max-depth",
        "36",
    ];
    let mut pruned_none = glass.to_vec();
    pruned_none.extend(["--min-ray-weight", "0"]);
    assert_bad_input(
        &pruned_none,
        "--max-depth 36: with transparency the ray tree",
        none,
    );
    // The default bailout (1/255) bounds it: it renders, by llvmpipe or the CPU.
    let dir = tempfile::tempdir().unwrap();
    let mut bounded = glass.to_vec();
    bounded.extend(["--backend", "cpu"]);
    let output = metaray(&bounded, dir.path());
    assert!(output.status.success(), "{}", stderr(&output));
}

/// Scene files are read once and bounded, like particle files: a file larger than its share of
/// the budget (parsed, TOML takes about 50 times its size: a 50 MB array took 2.6 GB) and
/// /dev/zero are refused naming the file.
#[test]
fn scene_files_are_read_within_the_memory_budget() {
    let lights = "  [1.0, 2.0, 3.0],\n".repeat(10_000);
    assert_bad_input(
        &["render", "big.toml", "--memory-budget", "1", "-o", "a.png"],
        "the share of the memory budget a scene file may have",
        |dir| write(dir, "big.toml", &format!("lights = [\n{lights}]\n")),
    );
    assert_bad_input(&["render", "/dev/zero", "-o", "a.png"], "/dev/zero", none);
}

/// What cannot be rendered in f32 is refused naming its flag: radiance past 1e20 (3e38 gave inf
/// and black pixels) and a focus distance whose square overflows (1e20 gave a white image).
#[test]
fn radiance_and_focus_beyond_f32_are_refused() {
    let path = ["render", "-o", "a.png", "--integrator", "path"];
    let with = |extra: &[&'static str]| {
        let mut args = path.to_vec();
        args.extend(extra);
        args
    };
    assert_bad_input(
        &with(&["--environment", "3e38,3e38,3e38"]),
        "from 0 to 1e20",
        none,
    );
    assert_bad_input(
        &with(&["--sphere-light", "0,8,0,1,3e38,1,1"]),
        "radiance from 0 to 1e20",
        none,
    );
    assert_bad_input(
        &with(&["--aperture", "1", "--focus-distance", "1e20"]),
        "--focus-distance",
        none,
    );
}

/// A scene file's setting that would be ignored is refused: extra array elements, anisotropic
/// kernels for balls that are ellipsoids already.
#[test]
fn ignored_scene_file_values_are_refused() {
    let cases = [
        (
            "[camera]\nposition = [0, 14, 40, 7]\n",
            "an array of 4 elements where 3 are expected",
        ),
        (
            "[ground]\ncolors = [[1, 1, 1], [0, 0, 0], [1, 0, 0]]\n",
            "where 2 are expected",
        ),
        (
            "[[lights]]\nposition = [0, 9, 0]\nintensity = [1, 0, 0, 5]\n",
            "where 3 are expected",
        ),
    ];
    for (text, needle) in cases {
        assert_bad_input(&["render", "s.toml", "-o", "a.png"], needle, |dir| {
            write(dir, "s.toml", text)
        });
    }
    let ellipsoids = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/ellipsoids.csv");
    assert_bad_input(
        &[
            "render",
            "--particles",
            ellipsoids,
            "--anisotropic",
            "-o",
            "a.png",
        ],
        "ellipsoids already",
        none,
    );
}

/// Scene-file messages: a `[[lights]]` typo names the field, a keyframe's bad camera names the
/// file, and the list of sections names `ground` once.
#[test]
fn scene_file_messages_name_what_is_wrong() {
    assert_bad_input(
        &["render", "s.toml", "-o", "a.png"],
        "unknown field `positon`",
        |dir| write(dir, "s.toml", "[[lights]]\npositon = [0, 9, 0]\n"),
    );
    let keyframe = "[[camera.keyframes]]\nframe = 0\nposition = [1, 2, 3]\nlook_at = [1, 2, 3]\n";
    assert_bad_input(&["render", "k.toml", "-o", "a.png"], "k.toml", |dir| {
        write(dir, "k.toml", keyframe)
    });
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "u.toml", "[grund]\nheight = 0\n");
    let output = metaray(&["render", "u.toml", "-o", "a.png"], dir.path());
    let err = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{err}");
    assert_eq!(err.matches("`ground`").count(), 1, "{err}");
}
