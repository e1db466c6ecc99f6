//! The path integrator through the binary: a frame renders (on the CPU under `auto`), and the
//! settings that do not apply to it are refused with the setting named.

mod common;
use common::{assert_bad_input, metaray_ok, write};

#[test]
fn a_path_traced_frame_renders_and_its_seed_decides_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let size = ["--width", "64", "--height", "48", "--spp", "2"];
    for (name, seed) in [("a.png", "3"), ("b.png", "3"), ("c.png", "4")] {
        let log = metaray_ok(
            &["render", "--integrator", "path", "--seed", seed, "-o", name],
            &size,
            d,
        );
        assert!(log.contains("backend: cpu"), "{log}");
    }
    let read = |name: &str| std::fs::read(d.join(name)).unwrap();
    assert_eq!(read("a.png"), read("b.png"), "one seed, two images");
    assert_ne!(read("a.png"), read("c.png"), "two seeds, one image");
}

/// Glass through the binary: the material and its absorption reach the path tracer. Clear
/// glass and glass that absorbs red alone, from the same seed: over the balls red drops, green
/// and blue stay nearly as they were.
#[test]
fn glass_renders_under_path_and_absorbs_by_channel() {
    let dir = tempfile::tempdir().unwrap();
    let glass = |absorption: &str, name: &str| {
        metaray_ok(
            &[
                "render",
                "--integrator",
                "path",
                "--material",
                "glass",
                "--ior",
                "1.33",
                "--absorption",
                absorption,
                "-o",
                name,
            ],
            &["--width", "48", "--height", "36", "--spp", "4"],
            dir.path(),
        );
        image::open(dir.path().join(name)).unwrap().to_rgb8()
    };
    let clear = glass("0,0,0", "clear.png");
    let red_absorbed = glass("3,0,0", "red.png");
    let mean = |img: &image::RgbImage, c: usize| {
        img.pixels().map(|p| p[c] as f64).sum::<f64>() / (img.width() * img.height()) as f64
    };
    let (red_before, red_after) = (mean(&clear, 0), mean(&red_absorbed, 0));
    assert!(
        red_after < 0.9 * red_before,
        "red absorption did not darken red: {red_before} -> {red_after}"
    );
    for c in [1, 2] {
        let (before, after) = (mean(&clear, c), mean(&red_absorbed, c));
        assert!(
            (after - before).abs() < 0.05 * before,
            "channel {c} changed from {before} to {after} under red absorption alone"
        );
    }
}

#[test]
fn settings_that_do_not_apply_are_refused() {
    for (flag, value) in [
        ("--transparency", "0.5"),
        ("--mirror", "0.2"),
        ("--ior", "1.4"),
    ] {
        assert_bad_input(
            &["render", "--integrator", "path", flag, value, "-o", "x.png"],
            &format!("{flag} {value}: "),
            |_| {},
        );
    }
    assert_bad_input(
        &[
            "render",
            "--integrator",
            "path",
            "--absorption",
            "1,1,1",
            "-o",
            "x.png",
        ],
        "--absorption [1, 1, 1]: applies to glass only (the material is diffuse)",
        |_| {},
    );
    assert_bad_input(
        &["render", "--material", "glass", "-o", "x.png"],
        "--material glass: applies to the path integrator",
        |_| {},
    );
    assert_bad_input(
        &["render", "--seed", "2", "-o", "x.png"],
        "--seed 2: seeds the path integrator",
        |_| {},
    );
    assert_bad_input(
        &["render", "s.toml", "-o", "x.png"],
        "[material] shininess = 12: is a Whitted shading setting",
        |d| {
            write(
                d,
                "s.toml",
                "[render]\nintegrator = \"path\"\n[material]\nshininess = 12\n",
            )
        },
    );
}

#[test]
fn lights_environments_lenses_and_buffers_are_checked() {
    let path = ["render", "--integrator", "path"];
    let refused: &[(&[&str], &str)] = &[
        (
            &["render", "--sphere-light", "0,4,0,1,5,5,5", "-o", "x.png"],
            "sphere lights are the path integrator's",
        ),
        (
            &["--sphere-light", "0,4,0,0,5,5,5", "-o", "x.png"],
            "--sphere-light",
        ),
        (
            &["--environment", "1,2", "-o", "x.png"],
            "--environment 1,2: a radiance is three",
        ),
        (
            &["--environment", "missing.exr", "-o", "x.png"],
            "--environment missing.exr: ",
        ),
        (
            &["--environment", "sky.txt", "-o", "x.png"],
            "an environment map is an OpenEXR (.exr) or Radiance (.hdr) image",
        ),
        (
            &[
                "--environment",
                "1,1,1",
                "--background",
                "1,0,0",
                "-o",
                "x.png",
            ],
            "--background [1, 0, 0]: conflicts with the environment",
        ),
        (
            &["--roughness", "0.3", "-o", "x.png"],
            "--roughness 0.3: applies to plastic, metal and glass",
        ),
        (
            &["--focus-distance", "3", "-o", "x.png"],
            "--focus-distance 3: focuses a lens",
        ),
        (
            &["--ao-distance", "2", "-o", "x.png"],
            "--ao-distance 2: applies to the ao buffer",
        ),
        (
            &["render", "--clamp", "2", "-o", "x.png"],
            "--clamp 2: clamps the path integrator's indirect light",
        ),
        (&["--clamp", "0", "-o", "x.png"], "--clamp"),
        (
            &["--min-ray-weight", "0.1", "-o", "x.png"],
            "--min-ray-weight 0.1: prunes the whitted integrator's rays",
        ),
        (
            &["render", "--min-ray-weight", "2", "-o", "x.png"],
            "--min-ray-weight 2: must be between 0 and 1",
        ),
    ];
    for (args, message) in refused {
        let args: Vec<&str> = if args[0] == "render" {
            args.to_vec()
        } else {
            path.iter().chain(args.iter()).copied().collect()
        };
        assert_bad_input(&args, message, |_| {});
    }
    assert_bad_input(
        &["render", "--aperture", "0.2", "-o", "x.png"],
        "--aperture 0.2: depth of field is the path integrator's",
        |_| {},
    );
    assert_bad_input(
        &["render", "s.toml", "-o", "x.png"],
        "a light gives intensity (a point) or radius and radiance (a sphere), not both",
        |d| {
            write(
                d,
                "s.toml",
                "[render]\nintegrator = \"path\"\n[[lights]]\nposition = [0, 4, 0]\nintensity = [1, 1, 1]\nradius = 1\nradiance = [2, 2, 2]\n",
            )
        },
    );
}

#[test]
fn a_scene_with_every_new_light_renders_and_writes_its_exr_layers() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A tiny equirectangular map (OpenEXR), relative to the scene file.
    metaray::image::write_exr(
        &d.join("sky.exr"),
        &metaray::image::ExrLayers {
            width: 8,
            height: 4,
            color: &[glam::Vec3::new(0.5, 0.6, 0.9); 32],
            depth: &[0.0; 32],
            normal: &[glam::Vec3::ZERO; 32],
            ao: &[1.0; 32],
            albedo: &[glam::Vec3::ZERO; 32],
            noisy: None,
        },
    )
    .unwrap();
    write(
        d,
        "s.toml",
        "[render]\nintegrator = \"path\"\n[environment]\nmap = \"sky.exr\"\n[camera]\naperture = 0.05\n\
         [material]\ntype = \"plastic\"\nroughness = 0.3\n[[lights]]\nposition = [0, 6, 2]\nradius = 1\nradiance = [40, 40, 40]\n",
    );
    let size = ["--width", "32", "--height", "24", "--spp", "4"];
    metaray_ok(&["render", "s.toml", "-o", "f.exr"], &size, d);
    let channels = metaray::image::read_exr_channels(&d.join("f.exr")).unwrap();
    let names: Vec<&str> = channels.iter().map(|(n, _)| n.as_str()).collect();
    for wanted in [
        "R", "G", "B", "Z", "N.X", "AO", "albedo.R", "albedo.G", "albedo.B",
    ] {
        assert!(names.contains(&wanted), "no {wanted} in {names:?}");
    }
    let ao = &channels.iter().find(|(n, _)| n == "AO").unwrap().1;
    assert!(ao.iter().all(|a| (0.0..=1.0).contains(a)));
    assert!(ao.iter().any(|&a| a < 1.0), "nothing is occluded");
    // The map and the sphere light each add light: the same scene with a black background
    // instead of the map, or without the sphere light, is darker.
    let mean_of = |file: &str, channel: &str| {
        let channels = metaray::image::read_exr_channels(&d.join(file)).unwrap();
        let values = &channels.iter().find(|(n, _)| n == channel).unwrap().1;
        values.iter().map(|&v| v as f64).sum::<f64>() / values.len() as f64
    };
    let scene = std::fs::read_to_string(d.join("s.toml")).unwrap();
    write(
        d,
        "no_map.toml",
        &scene.replace("map = \"sky.exr\"", "background = [0, 0, 0]"),
    );
    write(
        d,
        "no_light.toml",
        &scene.replace(
            "[[lights]]\nposition = [0, 6, 2]\nradius = 1\nradiance = [40, 40, 40]\n",
            "",
        ),
    );
    metaray_ok(&["render", "no_map.toml", "-o", "no_map.exr"], &size, d);
    metaray_ok(&["render", "no_light.toml", "-o", "no_light.exr"], &size, d);
    for channel in ["R", "G", "B"] {
        let full = mean_of("f.exr", channel);
        let without_map = mean_of("no_map.exr", channel);
        let without_light = mean_of("no_light.exr", channel);
        assert!(
            full > 1.5 * without_map,
            "{channel}: the map adds nothing ({without_map} -> {full})"
        );
        assert!(
            full > 1.05 * without_light,
            "{channel}: the sphere light adds nothing ({without_light} -> {full})"
        );
    }
    // The map is blue: where it lights the scene, blue leads red.
    assert!(mean_of("f.exr", "B") > 1.2 * mean_of("f.exr", "R"));
}
