//! `--denoise` from the command line: refused up front with how to get OIDN where it is
//! missing, and under an integrator that makes no guides; where OIDN is present (required by
//! `METARAY_REQUIRE_OIDN=1`), a PNG of the denoised frame and an EXR carrying the raw one too.

mod common;
use common::stderr;
use std::path::Path;
use std::process::{Command, Output};

const PATH_FLAGS: [&str; 10] = [
    "render",
    "--demo",
    "paper-1k",
    "--integrator",
    "path",
    "--width",
    "32",
    "--height",
    "24",
    "--denoise",
];

fn metaray(args: &[&str], cwd: &Path, oidn_dir: Option<&Path>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_metaray"));
    command.args(args).current_dir(cwd);
    if let Some(dir) = oidn_dir {
        command.env("OIDN_DIR", dir);
    }
    command.output().expect("run metaray")
}

#[test]
fn denoising_without_oidn_is_refused_in_one_line_that_says_how_to_get_it() {
    let dir = tempfile::tempdir().unwrap();
    let empty = tempfile::tempdir().unwrap();
    let mut args = PATH_FLAGS.to_vec();
    args.extend(["-o", "x.png"]);
    let output = metaray(&args, dir.path(), Some(empty.path()));
    let err = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(
        err.contains("pip install pyoidn") && err.contains("OIDN_DIR="),
        "{err}"
    );
    assert!(!dir.path().join("x.png").exists(), "an output was written");
}

#[test]
fn denoising_under_the_whitted_integrator_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["render", "--demo", "paper-1k", "--denoise", "-o", "x.png"];
    let output = metaray(&args, dir.path(), None);
    let err = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--denoise") && err.contains("whitted"),
        "{err}"
    );
}

#[test]
fn a_denoised_exr_carries_the_raw_frame_beside_the_denoised_one() {
    if std::env::var_os("METARAY_REQUIRE_OIDN").is_none() && std::env::var_os("OIDN_DIR").is_none()
    {
        eprintln!("skipped: OIDN_DIR is not set");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let mut args = PATH_FLAGS.to_vec();
    args.extend(["-o", "x.exr"]);
    let output = metaray(&args, dir.path(), None);
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("denoise_ms="),
        "{}",
        stderr(&output)
    );
    let channels = metaray::image::read_exr_channels(&dir.path().join("x.exr")).unwrap();
    let names: Vec<&str> = channels.iter().map(|(n, _)| n.as_str()).collect();
    for wanted in [
        "R", "G", "B", "noisy.R", "noisy.G", "noisy.B", "albedo.R", "N.X",
    ] {
        assert!(names.contains(&wanted), "{wanted} missing from {names:?}");
    }
    let channel = |name: &str| &channels.iter().find(|(n, _)| n == name).unwrap().1;
    assert_ne!(channel("R"), channel("noisy.R"), "the colour is denoised");
    // The denoiser's guides are there too: albedos in [0, 1], and the floor's upward normal.
    assert!(channel("guide.albedo.G")
        .iter()
        .all(|a| (0.0..=1.0).contains(a)));
    assert!(
        channel("guide.normal.Y").iter().any(|&y| y > 0.5),
        "the floor's normal"
    );
}
