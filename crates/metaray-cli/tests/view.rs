//! `metaray view` in a window on Xvfb (Mesa's llvmpipe draws it): its pictures are what
//! `metaray render` makes for the same camera, scripted input moves the camera as
//! `metaray_view::navigate` predicts, play advances frames, and a corrupt frame of a sequence
//! shows its message while the view goes on.

mod common;

use common::{mean_difference, metaray, stderr};
use metaray::camera::Camera;
use std::path::Path;
use std::process::{Command, Output};

/// `metaray view ARGS` in a virtual X server, or `None` (the test skips) where there is none
/// and METARAY_REQUIRE_DISPLAY is unset (the test command sets it).
fn view(args: &[&str], cwd: &Path) -> Option<Output> {
    let found = Command::new("xvfb-run").arg("--help").output().is_ok();
    if !found {
        assert!(
            std::env::var_os("METARAY_REQUIRE_DISPLAY").is_none(),
            "xvfb-run is missing (apt-get install xvfb xauth)"
        );
        eprintln!("skipped: no xvfb-run");
        return None;
    }
    // xvfb-run -a picks a free display number racily: one virtual server at a time.
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let output = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1024x768x24"])
        .arg(env!("CARGO_BIN_EXE_metaray"))
        .arg("view")
        .args(args)
        .current_dir(cwd)
        .env("NODEVICE_SELECT", "1")
        .output()
        .expect("run xvfb-run");
    Some(output)
}

/// The `view:` summary line's `key=value` fields.
fn summary(output: &Output) -> std::collections::HashMap<String, String> {
    let text = stderr(output);
    let line = text
        .lines()
        .rfind(|l| l.starts_with("view: frame="))
        .unwrap_or_else(|| panic!("no summary line in: {text}"));
    line["view: ".len()..]
        .split_whitespace()
        .filter_map(|field| field.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

fn vec3(text: &str) -> glam::Vec3 {
    let v: Vec<f32> = text.split(',').map(|c| c.parse().unwrap()).collect();
    glam::Vec3::new(v[0], v[1], v[2])
}

fn camera_of(fields: &std::collections::HashMap<String, String>) -> Camera {
    Camera {
        position: vec3(&fields["camera-pos"]),
        look_at: vec3(&fields["look-at"]),
        up: vec3(&fields["up"]),
        fov_y_degrees: fields["fov"].parse().unwrap(),
    }
}

const SIZE: [&str; 4] = ["--width", "160", "--height", "120"];

#[test]
fn the_default_view_is_what_render_makes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = [&["--demo", "paper-1k"][..], &SIZE].concat();
    let Some(shown) = view(&[&args[..], &["--screenshot", "view.png"]].concat(), d) else {
        return;
    };
    assert!(shown.status.success(), "{}", stderr(&shown));
    let rendered = metaray(
        &[&["render"][..], &args, &["-o", "render.png", "-q"]].concat(),
        d,
    );
    assert!(rendered.status.success(), "{}", stderr(&rendered));
    let difference = mean_difference(&d.join("view.png"), &d.join("render.png"));
    assert!(difference <= 1.0, "mean difference {difference}");
    let fields = summary(&shown);
    assert_eq!(fields["frame"], "0");
    assert_eq!(fields["balls"], "1000");
}

#[test]
fn a_scripted_orbit_and_zoom_move_the_camera_as_predicted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("orbit.txt"),
        "# orbit, then zoom\ndrag left 80 -30\nwheel 2\n",
    )
    .unwrap();
    let args = [&["--demo", "paper-1k"][..], &SIZE].concat();
    let Some(shown) = view(
        &[
            &args[..],
            &[
                "--script",
                "orbit.txt",
                "--screenshot",
                "view.png",
                "--screenshot-window",
                "window.png",
            ],
        ]
        .concat(),
        d,
    ) else {
        return;
    };
    assert!(shown.status.success(), "{}", stderr(&shown));
    // The camera the summary names is the one navigate predicts from the demo's camera.
    let overrides = metaray::job::Overrides {
        demo: Some("paper-1k".into()),
        width: Some(160),
        height: Some(120),
        ..Default::default()
    };
    let job = metaray::job::RenderJob::resolve(None, &overrides).unwrap();
    let start = job.first_template().unwrap().camera;
    let predicted =
        metaray_view::navigate::zoom(&metaray_view::navigate::orbit(&start, 80.0, -30.0), 2.0);
    let camera = camera_of(&summary(&shown));
    assert!(
        (camera.position - predicted.position).length() < 1e-3,
        "{camera:?} vs {predicted:?}"
    );
    assert!((camera.look_at - predicted.look_at).length() < 1e-3);
    assert!(
        (camera.position - start.position).length() > 1.0,
        "the camera moved"
    );
    // Its picture is what render makes for that camera.
    let fields = summary(&shown);
    // `=` keeps clap from reading a negative coordinate as a flag.
    let camera_flags: Vec<String> = ["camera-pos", "look-at", "up", "fov"]
        .iter()
        .map(|key| format!("--{key}={}", fields[*key]))
        .collect();
    let camera_flags: Vec<&str> = camera_flags.iter().map(String::as_str).collect();
    let rendered = metaray(
        &[
            &["render"][..],
            &args,
            &camera_flags,
            &["-o", "render.png", "-q"],
        ]
        .concat(),
        d,
    );
    assert!(rendered.status.success(), "{}", stderr(&rendered));
    let difference = mean_difference(&d.join("view.png"), &d.join("render.png"));
    assert!(difference <= 1.0, "mean difference {difference}");
    // The window as shown: the picture under the overlay, at the window's size.
    let window = image::open(d.join("window.png")).unwrap();
    assert_eq!((window.width(), window.height()), (160, 120));
}

#[test]
fn play_advances_frames_and_shows_the_demo_at_their_times() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("play.txt"), "key space\nwait 3\n").unwrap();
    let args = [&["--demo", "paper-1k"][..], &SIZE].concat();
    let Some(shown) = view(
        &[
            &args[..],
            &["--script", "play.txt", "--screenshot", "view.png"],
        ]
        .concat(),
        d,
    ) else {
        return;
    };
    assert!(shown.status.success(), "{}", stderr(&shown));
    let fields = summary(&shown);
    let frame: u32 = fields["frame"].parse().unwrap();
    assert_eq!(frame, 3, "{fields:?}");
    let rendered = metaray(
        &[
            &["render"][..],
            &args,
            &["--time", &fields["time"], "-o", "render.png", "-q"],
        ]
        .concat(),
        d,
    );
    assert!(rendered.status.success(), "{}", stderr(&rendered));
    assert!(mean_difference(&d.join("view.png"), &d.join("render.png")) <= 1.0);
    // --frames N renders N frames and saves the last.
    let Some(recorded) = view(
        &[&args[..], &["--frames", "3", "--screenshot", "third.png"]].concat(),
        d,
    ) else {
        return;
    };
    assert!(recorded.status.success(), "{}", stderr(&recorded));
    assert_eq!(summary(&recorded)["frame"], "2");
}

#[test]
fn a_corrupt_frame_shows_its_message_and_the_view_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = "x,y,z,radius\n0,0,0,1\n0.8,0.2,0,1\n";
    std::fs::write(d.join("f_0.csv"), good).unwrap();
    std::fs::write(d.join("f_1.csv"), "x,y,z,radius\n0,0\n").unwrap();
    std::fs::write(d.join("f_2.csv"), good).unwrap();
    std::fs::write(d.join("step.txt"), "key right\nkey right\n").unwrap();
    let Some(shown) = view(
        &[
            &["--particles", "f_{}.csv"][..],
            &SIZE,
            &["--script", "step.txt", "--screenshot", "view.png"],
        ]
        .concat(),
        d,
    ) else {
        return;
    };
    assert!(shown.status.success(), "{}", stderr(&shown));
    let text = stderr(&shown);
    assert!(
        text.contains("view: frame 1: ") && text.contains("f_1.csv"),
        "{text}"
    );
    let fields = summary(&shown);
    assert_eq!(fields["frame"], "2");
    assert_eq!(fields["failed_frames"], "1");
    assert!(d.join("view.png").is_file());
}

#[test]
fn without_a_display_view_exits_2_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_metaray"))
        .args(["view", "--demo", "paper-1k"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2), "{}", stderr(&output));
    let text = stderr(&output);
    let last = text.lines().last().unwrap_or("");
    assert!(last.starts_with("error: no display found"), "{text}");
    // A bad script is bad input, named by file and line, before any window opens.
    std::fs::write(dir.path().join("bad.txt"), "wheel 1\nkey tab\n").unwrap();
    let output = metaray(&["view", "--script", "bad.txt"], dir.path());
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr(&output).contains("bad.txt:2: unknown key 'tab'"),
        "{}",
        stderr(&output)
    );
}

/// The `D` key denoises the path-traced view from its passes' own guides: the scripted final
/// picture denoised is what `metaray render --denoise` makes (where OIDN is; required by
/// METARAY_REQUIRE_OIDN).
#[test]
fn the_d_key_denoises_the_path_traced_view() {
    if metaray::denoise::check_available().is_err() {
        assert!(
            std::env::var_os("METARAY_REQUIRE_OIDN").is_none(),
            "OIDN is missing"
        );
        eprintln!("skipped: no OIDN");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("denoise.txt"), "key d\n").unwrap();
    let args = [
        &["--demo", "paper-1k", "--integrator", "path", "--spp", "8"][..],
        &SIZE,
    ]
    .concat();
    let Some(shown) = view(
        &[
            &args[..],
            &["--script", "denoise.txt", "--screenshot", "view.png"],
        ]
        .concat(),
        d,
    ) else {
        return;
    };
    assert!(shown.status.success(), "{}", stderr(&shown));
    assert_eq!(summary(&shown)["denoised"], "true");
    for (name, extra) in [("denoised.png", &["--denoise"][..]), ("raw.png", &[][..])] {
        let rendered = metaray(
            &[&["render"][..], &args, extra, &["-o", name, "-q"]].concat(),
            d,
        );
        assert!(rendered.status.success(), "{}", stderr(&rendered));
    }
    let denoised = mean_difference(&d.join("view.png"), &d.join("denoised.png"));
    let raw = mean_difference(&d.join("view.png"), &d.join("raw.png"));
    assert!(
        denoised <= 1.0 && raw > 2.0 * denoised,
        "denoised {denoised}, raw {raw}"
    );
}
