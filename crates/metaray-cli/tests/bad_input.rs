//! Bad input end to end: exit 2, one line naming the file, flag or value, no panic, no file
//! left behind.

mod common;

use common::{assert_bad_input, metaray_ok, stderr, write};
use std::path::Path;
use std::process::Command;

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
            &["render", "--aov", "specular", "-o", "x.png"],
            "--aov specular",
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
