//! Ellipsoids from particle files and Yu & Turk's anisotropic kernels, through the binary.

mod common;
use common::{assert_bad_input, mean_difference, metaray, metaray_ok, stderr, write};

const ELLIPSOIDS: &str = "x,y,z,radius,sx,sy,sz,qw,qx,qy,qz\n\
    0,0,0,1,2.0,0.5,0.7,0.9,0.3,0.2,0.1\n\
    1.2,0.3,0,1,0.6,1.5,0.8,0.5,-0.5,0.5,0.5\n\
    -1,0.5,0.4,0.8,1,1,1,1,0,0,0\n";

#[test]
fn an_ellipsoid_csv_renders_and_differs_from_its_spheres() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "e.csv", ELLIPSOIDS);
    let spheres: String = ELLIPSOIDS
        .lines()
        .map(|l| l.split(',').take(4).collect::<Vec<_>>().join(","))
        .collect::<Vec<_>>()
        .join("\n");
    write(d, "s.csv", &spheres);
    let size = [
        "--width",
        "96",
        "--height",
        "72",
        "--camera-pos",
        "0,1,9",
        "--look-at",
        "0,0,0",
    ];
    metaray_ok(&["render", "--particles", "e.csv", "-o", "e.png"], &size, d);
    metaray_ok(&["render", "--particles", "s.csv", "-o", "s.png"], &size, d);
    let auto = metaray_ok(
        &[
            "render",
            "--particles",
            "e.csv",
            "-o",
            "auto.png",
            "--backend",
            "auto",
        ],
        &size,
        d,
    );
    assert!(!auto.contains("panicked"), "{auto}");
    assert!(
        mean_difference(&d.join("e.png"), &d.join("s.png")) > 2.0,
        "the ellipsoids look like spheres"
    );
}

#[test]
fn bad_axes_are_refused_with_the_file_and_particle() {
    let cases = [
        (
            "x,y,z,radius,sx,sy,sz\n0,0,0,1,1,1,1\n0,1,0,1,1,-2,1\n",
            "sx, sy, sz = (1, -2, 1): each must be a finite number > 0",
        ),
        (
            "x,y,z,radius,sx,sy,sz\n0,0,0,1,1,nan,1\n",
            "bad.csv:2: column 'sy'",
        ),
        (
            "x,y,z,radius,sx,sy,sz\n0,0,0,1,0,1,1\n",
            "sx, sy, sz = (0, 1, 1)",
        ),
        (
            "x,y,z,radius,sx,sy,sz\n0,0,0,1,1e30,1,1\n",
            "sx, sy, sz = (1e30, 1, 1): the longest is more than 10000 times the shortest",
        ),
        (
            "x,y,z,radius,sx,sy,sz\n0,0,0,1,1e-40,1,1\n",
            "more than 10000 times",
        ),
        ("x,y,z,radius,qw,qx,qy,qz\n0,0,0,1,0,0,0,0\n", "quaternion"),
        ("x,y,z,radius,sx,sy\n0,0,0,1,1,1\n", "sx, sy, sz"),
    ];
    for (text, needle) in cases {
        assert_bad_input(
            &["render", "--particles", "bad.csv", "-o", "x.png"],
            needle,
            |d| write(d, "bad.csv", text),
        );
        assert_bad_input(
            &["render", "--particles", "bad.csv", "-o", "x.png"],
            "bad.csv",
            |d| write(d, "bad.csv", text),
        );
    }
    // A quaternion past f32's square root is a rotation as any other: normalised in f64.
    let dir = tempfile::tempdir().unwrap();
    for (name, q) in [
        ("big", "3e38,3e38,0,0"),
        ("unit", "0.70710677,0.70710677,0,0"),
    ] {
        let text = format!("x,y,z,radius,sx,sy,sz,qw,qx,qy,qz\n0,0,0,1,2,1,0.5,{q}\n");
        write(dir.path(), &format!("{name}.csv"), &text);
        let args = [
            "render",
            "--particles",
            &format!("{name}.csv"),
            "-o",
            &format!("{name}.png"),
        ];
        let output = metaray(&args, dir.path());
        assert!(output.status.success(), "{}", stderr(&output));
    }
    assert_eq!(
        std::fs::read(dir.path().join("big.png")).unwrap(),
        std::fs::read(dir.path().join("unit.png")).unwrap()
    );
    // The particle's index: the second row.
    assert_bad_input(
        &["render", "--particles", "bad.csv", "-o", "x.png"],
        "particle 1",
        |d| write(d, "bad.csv", cases[0].0),
    );
}

#[test]
fn anisotropic_kernels_render_sph_data_and_change_the_surface() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A small block of fluid at rest: a lattice at spacing 2r, r = 0.05.
    let mut csv = String::from("x,y,z\n");
    for i in 0..10 {
        for j in 0..5 {
            for k in 0..10 {
                let jitter = ((i * 7 + j * 13 + k * 5) % 11) as f32 * 0.002;
                csv += &format!(
                    "{},{},{}\n",
                    0.1 * i as f32 + jitter,
                    0.1 * j as f32,
                    0.1 * k as f32
                );
            }
        }
    }
    write(d, "fluid.csv", &csv);
    let base = [
        "render",
        "--particles",
        "fluid.csv",
        "--particle-radius",
        "0.05",
        "--width",
        "80",
        "--height",
        "60",
    ];
    metaray_ok(&base, &["-o", "iso.png"], d);
    metaray_ok(&base, &["-o", "aniso.png", "--anisotropic"], d);
    metaray_ok(
        &base,
        &[
            "-o",
            "tuned.png",
            "--anisotropic",
            "--aniso-max-ratio",
            "2",
            "--aniso-smoothing",
            "0.5",
            "--aniso-min-neighbors",
            "10",
        ],
        d,
    );
    assert!(mean_difference(&d.join("iso.png"), &d.join("aniso.png")) > 0.5);
    assert!(mean_difference(&d.join("aniso.png"), &d.join("tuned.png")) > 0.1);
    assert_bad_input(
        &[
            "render",
            "--particles",
            "fluid.csv",
            "--aniso-smoothing",
            "0.5",
            "-o",
            "x.png",
        ],
        "--anisotropic",
        |dir| write(dir, "fluid.csv", &csv),
    );
    assert_bad_input(
        &[
            "render",
            "--particles",
            "fluid.csv",
            "--anisotropic",
            "--aniso-max-ratio",
            "0.5",
            "--particle-radius",
            "0.05",
            "-o",
            "x.png",
        ],
        "--aniso-max-ratio",
        |dir| write(dir, "fluid.csv", &csv),
    );
}

#[test]
fn a_ply_with_the_same_columns_renders_the_same_ellipsoids() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "e.csv", ELLIPSOIDS);
    let rows: Vec<&str> = ELLIPSOIDS.lines().skip(1).collect();
    let mut ply = format!("ply\nformat ascii 1.0\nelement vertex {}\n", rows.len());
    for name in [
        "x", "y", "z", "radius", "sx", "sy", "sz", "qw", "qx", "qy", "qz",
    ] {
        ply += &format!("property float {name}\n");
    }
    ply += "end_header\n";
    for row in &rows {
        ply += &row.replace(',', " ");
        ply += "\n";
    }
    write(d, "e.ply", &ply);
    let size = [
        "--width",
        "64",
        "--height",
        "48",
        "--camera-pos",
        "0,1,9",
        "--look-at",
        "0,0,0",
    ];
    metaray_ok(
        &["render", "--particles", "e.csv", "-o", "csv.png"],
        &size,
        d,
    );
    metaray_ok(
        &["render", "--particles", "e.ply", "-o", "ply.png"],
        &size,
        d,
    );
    assert_eq!(
        std::fs::read(d.join("csv.png")).unwrap(),
        std::fs::read(d.join("ply.png")).unwrap()
    );
}
