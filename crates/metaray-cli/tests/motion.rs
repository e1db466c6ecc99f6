//! Motion blur from the command line: a blurred frame of a SPlisHSPlasH file from its
//! `velocity` attribute, and each bad value refused up front with exit 2 in one line naming the
//! flag, the file or the particle.

mod common;
use common::{assert_bad_input, mean_difference, metaray_ok, write};
use std::path::Path;

const FLUID: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/data/ParticleData_Fluid_5.vtk"
);

fn fluid_flags<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "render",
        "--particles",
        FLUID,
        "--particle-radius",
        "0.025",
        "--width",
        "48",
        "--height",
        "36",
        "--backend",
        "cpu",
    ];
    args.extend_from_slice(extra);
    if !args.contains(&"-o") {
        args.extend(["-o", "x.png"]);
    }
    args
}

#[test]
fn a_blurred_frame_of_a_splishsplash_file_differs_from_its_instant() {
    let dir = tempfile::tempdir().unwrap();
    metaray_ok(&fluid_flags(&["-o", "still.png"]), &[], dir.path());
    metaray_ok(
        &fluid_flags(&["--shutter", "0", "-o", "zero.png"]),
        &[],
        dir.path(),
    );
    // The file's velocities are metres per second; a long interval makes them show at 48×36.
    let blur = [
        "--shutter",
        "1",
        "--frame-interval",
        "0.5",
        "-o",
        "blur.png",
    ];
    metaray_ok(&fluid_flags(&blur), &[], dir.path());
    let at = |name: &str| dir.path().join(name);
    assert_eq!(
        std::fs::read(at("still.png")).unwrap(),
        std::fs::read(at("zero.png")).unwrap(),
        "shutter 0 is the still frame"
    );
    let moved = mean_difference(&at("still.png"), &at("blur.png"));
    assert!(moved > 0.5, "the blurred frame moved by {moved} levels");
}

#[test]
fn bad_shutters_are_refused() {
    assert_bad_input(&fluid_flags(&["--shutter", "-0.5"]), "--shutter", |_| {});
    assert_bad_input(&fluid_flags(&["--shutter", "1.5"]), "--shutter", |_| {});
    assert_bad_input(&fluid_flags(&["--shutter", "nan"]), "--shutter", |_| {});
    assert_bad_input(
        &fluid_flags(&["--shutter", "0.5", "--frame-interval", "-1"]),
        "--frame-interval",
        |_| {},
    );
    assert_bad_input(
        &fluid_flags(&["--shutter-position", "start"]),
        "--shutter-position",
        |_| {},
    );
    assert_bad_input(
        &fluid_flags(&["--shutter", "0.5", "--shutter-position", "middle"]),
        "--shutter-position",
        |_| {},
    );
}

#[test]
fn velocities_that_are_missing_not_vectors_or_not_finite_are_refused() {
    let missing = fluid_flags(&["--shutter", "0.5", "--velocity-attr", "speed"]);
    assert_bad_input(&missing, "no such attribute", |_| {});
    let scalar = fluid_flags(&["--shutter", "0.5", "--velocity-attr", "id"]);
    assert_bad_input(&scalar, "not 3", |_| {});
    let nan_file = |dir: &Path| {
        write(
            dir,
            "drops.extxyz",
            "2\nProperties=species:S:1:pos:R:3:velocity:R:3\n\
             H 0 0 0 0 0 0\nH 1 0 0 nan 0 0\n",
        )
    };
    let args = [
        "render",
        "--particles",
        "drops.extxyz",
        "--shutter",
        "0.5",
        "-o",
        "x.png",
    ];
    assert_bad_input(&args, "particle 1", nan_file);
    assert_bad_input(&args, "drops.extxyz", nan_file);
    let still = |dir: &Path| {
        write(
            dir,
            "still.extxyz",
            "1\nProperties=species:S:1:pos:R:3\nH 0 0 0\n",
        )
    };
    let args = [
        "render",
        "--particles",
        "still.extxyz",
        "--shutter",
        "0.5",
        "-o",
        "x.png",
    ];
    assert_bad_input(&args, "--velocity-attr", still);
}
