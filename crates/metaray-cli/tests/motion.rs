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

/// An extended XYZ frame of hydrogen atoms at `positions`, with `ids` and, when given,
/// `velocities`.
fn xyz_frame(
    positions: &[[f32; 3]],
    ids: Option<&[i64]>,
    velocities: Option<&[[f32; 3]]>,
) -> String {
    let mut properties = "species:S:1:pos:R:3".to_string();
    if ids.is_some() {
        properties += ":id:I:1";
    }
    if velocities.is_some() {
        properties += ":velocity:R:3";
    }
    let mut text = format!("{}\nProperties={properties}\n", positions.len());
    for (i, p) in positions.iter().enumerate() {
        text += &format!("H {} {} {}", p[0], p[1], p[2]);
        if let Some(ids) = ids {
            text += &format!(" {}", ids[i]);
        }
        if let Some(v) = velocities {
            text += &format!(" {} {} {}", v[i][0], v[i][1], v[i][2]);
        }
        text += "\n";
    }
    text
}

#[test]
fn velocities_from_the_next_frame_by_id_agree_with_the_files_own() {
    let dir = tempfile::tempdir().unwrap();
    let positions: Vec<[f32; 3]> = (0..24)
        .map(|i| {
            let a = i as f32 * 0.7;
            [3.0 * a.cos(), 0.4 * i as f32 - 4.0, 3.0 * a.sin()]
        })
        .collect();
    let velocities: Vec<[f32; 3]> = (0..24)
        .map(|i| [if i % 2 == 0 { 1.5 } else { -1.0 }, 0.5, 0.0])
        .collect();
    let ids: Vec<i64> = (0..24).map(|i| 100 + i).collect();
    // The next frame lists its particles in another order: matched by id, not by index.
    let moved: Vec<([f32; 3], i64)> = positions
        .iter()
        .zip(&velocities)
        .zip(&ids)
        .map(|((p, v), id)| ([p[0] + v[0], p[1] + v[1], p[2] + v[2]], *id))
        .rev()
        .collect();
    let (next_positions, next_ids): (Vec<_>, Vec<_>) = moved.into_iter().unzip();
    write(
        dir.path(),
        "seq_1.extxyz",
        &xyz_frame(&positions, Some(&ids), None),
    );
    write(
        dir.path(),
        "seq_2.extxyz",
        &xyz_frame(&next_positions, Some(&next_ids), None),
    );
    write(
        dir.path(),
        "own_1.extxyz",
        &xyz_frame(&positions, None, Some(&velocities)),
    );
    let blur = [
        "--shutter",
        "1",
        "--frame-interval",
        "1",
        "--width",
        "64",
        "--height",
        "48",
    ];
    let by_id = [
        "render",
        "--particles",
        "seq_{}.extxyz",
        "--frames",
        "1..2",
        "-o",
        "id_{}.png",
    ];
    metaray_ok(&by_id, &blur, dir.path());
    metaray_ok(
        &["render", "--particles", "own_1.extxyz", "-o", "own.png"],
        &blur,
        dir.path(),
    );
    metaray_ok(
        &[
            "render",
            "--particles",
            "own_1.extxyz",
            "-o",
            "still.png",
            "--width",
            "64",
            "--height",
            "48",
        ],
        &[],
        dir.path(),
    );
    let at = |name: &str| dir.path().join(name);
    let apart = mean_difference(&at("id_1.png"), &at("own.png"));
    let moved = mean_difference(&at("still.png"), &at("own.png"));
    assert!(
        apart < 0.2 && moved > 2.0,
        "by id vs own {apart}, blurred vs still {moved}"
    );
    // Without ids, or with one the next frame lacks, nothing is guessed.
    let no_ids = |dir: &Path| {
        write(dir, "bare_1.extxyz", &xyz_frame(&positions, None, None));
        write(dir, "bare_2.extxyz", &xyz_frame(&positions, None, None));
    };
    let bare = [
        "render",
        "--particles",
        "bare_{}.extxyz",
        "--frames",
        "1..2",
        "--shutter",
        "0.5",
        "-o",
        "b_{}.png",
    ];
    assert_bad_input(&bare, "'id'", no_ids);
    let lost = |dir: &Path| {
        let mut fewer = next_ids.clone();
        fewer[0] = 7;
        write(
            dir,
            "lost_1.extxyz",
            &xyz_frame(&positions, Some(&ids), None),
        );
        write(
            dir,
            "lost_2.extxyz",
            &xyz_frame(&next_positions, Some(&fewer), None),
        );
    };
    let lost_args = [
        "render",
        "--particles",
        "lost_{}.extxyz",
        "--frames",
        "1..2",
        "--shutter",
        "0.5",
        "-o",
        "l_{}.png",
    ];
    assert_bad_input(&lost_args, "is not in", lost);
}

/// A keyframed camera blurs over the shutter: the frame differs from its instant, and a
/// keyframe whose field of view leaves the valid range within the shutter is refused.
#[test]
fn a_keyframed_camera_blurs_over_the_shutter() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "orbit.toml",
        "[particles]\ndemo = \"paper-1k\"\n[[camera.keyframes]]\nframe = 0\nposition = [0, 14, 40]\n\
         look_at = [0, 8, 0]\n[[camera.keyframes]]\nframe = 2\nposition = [40, 18, 0]\nlook_at = [0, 8, 0]\n",
    );
    let base = [
        "render",
        "orbit.toml",
        "--frames",
        "1..2",
        "--width",
        "48",
        "--height",
        "36",
        "--backend",
        "cpu",
    ];
    metaray_ok(&base, &["-o", "still_{}.png"], dir.path());
    metaray_ok(&base, &["--shutter", "1", "-o", "blur_{}.png"], dir.path());
    let at = |name: &str| dir.path().join(name);
    let moved = mean_difference(&at("still_1.png"), &at("blur_1.png"));
    assert!(moved > 1.0, "the blurred frame moved by {moved} levels");
    // The eye passes through the target half a frame later: the shutter's closing camera
    // has no view.
    let through = |dir: &Path| {
        write(
            dir,
            "through.toml",
            "[particles]\ndemo = \"paper-1k\"\n[[camera.keyframes]]\nframe = 1\nposition = [0, 8, -10]\n\
             look_at = [0, 8, 0]\n[[camera.keyframes]]\nframe = 2\nposition = [0, 8, 10]\nlook_at = [0, 8, 0]\n",
        )
    };
    let args = [
        "render",
        "through.toml",
        "--frames",
        "1..2",
        "--shutter",
        "1",
        "--width",
        "48",
        "--height",
        "36",
        "-o",
        "t_{}.png",
    ];
    assert_bad_input(&args, "under the shutter", through);
}
