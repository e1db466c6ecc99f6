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

#[test]
fn glass_renders_under_path() {
    let dir = tempfile::tempdir().unwrap();
    let glass = [
        "render",
        "--integrator",
        "path",
        "--material",
        "glass",
        "--ior",
        "1.33",
        "--absorption",
        "0.5,0.2,0.1",
        "--width",
        "48",
        "--height",
        "36",
        "-o",
        "g.png",
    ];
    metaray_ok(&glass, &[], dir.path());
    metaray_ok(
        &glass[..3],
        &["--width", "48", "--height", "36", "-o", "d.png"],
        dir.path(),
    );
    let read = |name: &str| std::fs::read(dir.path().join(name)).unwrap();
    assert_ne!(read("g.png"), read("d.png"), "glass looks diffuse");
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
