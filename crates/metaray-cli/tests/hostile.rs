//! What a hostile or unlucky user does to the binary: bombs, endless and piped inputs, absurd
//! numbers, unwritable outputs, huge lines. Each gets exit 2 and one short line naming what is
//! wrong, and leaves no output; what works through a pipe works as it does from a file.

mod common;

use common::{assert_bad_input, metaray, stderr, write};
use std::io::Write as _;
use std::path::Path;
use std::process::Command;

const WATER_XYZ: &str = "3\nwater\nO 0 0 0\nH 0.0957 0 0\nH -0.024 0.0927 0\n";

fn none(_: &Path) {}

/// Runs `script` under `sh -c` in `dir`, with `$M` the binary.
fn shell(script: &str, dir: &Path) -> std::process::Output {
    Command::new("bash")
        .args(["-c", script])
        .env("M", env!("CARGO_BIN_EXE_metaray"))
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn positions_without_a_radius_column_take_the_sph_radius() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "p.csv", "x,y,z\n0,0,0\n0.05,0,0\n0,0.05,0\n");
    for flags in [["--particle-radius", "0.025"], ["--radius", "0.1"]] {
        let mut args = vec!["render", "--particles", "p.csv", "-q", "-o", "p.png"];
        args.extend(flags);
        let output = metaray(&args, dir.path());
        assert!(output.status.success(), "{flags:?}: {}", stderr(&output));
        assert!(metaray::image::is_complete_frame(&dir.path().join("p.png")));
    }
    assert_bad_input(
        &["render", "--particles", "p.csv", "-o", "p.png"],
        "no radius",
        |d| write(d, "p.csv", "x,y,z\n0,0,0\n"),
    );
}

#[test]
fn a_collection_with_a_multibyte_character_at_a_quote_is_refused() {
    assert_bad_input(
        &["render", "--particles", "c.pvd", "-o", "x.png"],
        "c.pvd",
        |d| {
            write(
                d,
                "c.pvd",
                "<VTKFile type=\"Collection\"><Collection>\n<DataSet timestep=\"0\" file=é.vtu\"/>\n</Collection></VTKFile>\n",
            )
        },
    );
}

/// Small compressed files that declare hundreds of millions of points: refused by the budget
/// before anything is allocated for them.
#[test]
fn bombs_that_declare_huge_counts_are_refused_by_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    // A VTU whose points (150 M × 12 bytes) are zlib blocks of zeros: 2.7 MB on disk.
    let points: u64 = 150_000_000;
    let bytes = points * 12;
    let block: u64 = 32_768;
    let blocks = bytes.div_ceil(block);
    let last = bytes - (blocks - 1) * block;
    let zeros = {
        let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
        e.write_all(&vec![0u8; block as usize]).unwrap();
        e.finish().unwrap()
    };
    let mut appended = Vec::new();
    for v in [blocks, block, last] {
        appended.extend(v.to_le_bytes());
    }
    for _ in 0..blocks {
        appended.extend((zeros.len() as u64).to_le_bytes());
    }
    for _ in 0..blocks {
        appended.extend(&zeros);
    }
    let mut vtu = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\">\n<UnstructuredGrid>\n<Piece NumberOfPoints=\"{points}\" NumberOfCells=\"0\">\n<Points>\n<DataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"0\"/>\n</Points>\n</Piece>\n</UnstructuredGrid>\n<AppendedData encoding=\"raw\">\n_"
    )
    .into_bytes();
    vtu.extend(appended);
    vtu.extend(b"\n</AppendedData>\n</VTKFile>\n");
    std::fs::write(dir.path().join("bomb.vtu"), &vtu).unwrap();
    // A BGEO of two points whose header says 100 M, gzip'd with megabytes of zeros after it.
    let two = metaray::particles::Particles {
        positions: vec![glam::Vec3::ZERO, glam::Vec3::X],
        attributes: vec![],
        default_radius_scale: 1.0,
    };
    let mut bgeo = metaray::particles::bgeo::write(&two);
    bgeo[9..13].copy_from_slice(&100_000_000i32.to_be_bytes());
    bgeo.extend(vec![0u8; 64 << 20]);
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    e.write_all(&bgeo).unwrap();
    std::fs::write(dir.path().join("bomb.bgeo.gz"), e.finish().unwrap()).unwrap();
    for (file, needle) in [
        ("bomb.vtu", "memory budget"),
        ("bomb.bgeo.gz", "100000000 points"),
    ] {
        let script = format!(
            "ulimit -v 2097152; exec \"$M\" render --particles {file} --radius 0.5 --memory-budget 100 -q -o out.png"
        );
        let output = shell(&script, dir.path());
        let err = stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{file}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{file}: {err}");
        assert!(err.contains(file) && err.contains(needle), "{file}: {err}");
        assert!(!dir.path().join("out.png").exists());
    }
}

/// Devices and pipes: refused after their first bytes when they cannot be the format, read once
/// (not opened twice) when they hold a file.
#[test]
fn endless_and_piped_inputs_are_read_once_and_bounded() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "water.xyz", WATER_XYZ);
    for (device, format, needle) in [
        ("/dev/zero", "ply", "not a PLY file"),
        ("/dev/zero", "xyz", "NUL"),
        ("/dev/zero", "vtk", "not a VTK file"),
        ("/dev/zero", "bgeo", "not a BGEO file"),
        ("/dev/urandom", "csv", "/dev/urandom"),
        ("/dev/urandom", "lammps", "/dev/urandom"),
        ("/dev/zero", "pdb", "NUL"),
    ] {
        let script = format!(
            "ulimit -v 2097152; exec timeout 60 \"$M\" render --particles {device} --format {format} --radius 0.5 -q -o out.png"
        );
        let output = shell(&script, dir.path());
        let err = stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{device} {format}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{device}: {err}");
        assert!(err.contains(needle), "{device} {format}: {err}");
        assert!(err.len() < 400, "{device} {format}: a long error: {err}");
    }
    // An endless text stream stops at the budget.
    let output = shell(
        "yes 'H 0 0 0' | timeout 60 \"$M\" render --particles /dev/stdin --format xyz --radius 0.5 --memory-budget 16 -q -o out.png",
        dir.path(),
    );
    let err = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{err}");
    // The budget the flag gives (16 MiB), not the default: the scan for frames is within it.
    assert!(err.contains("memory budget of 16777216 bytes"), "{err}");
    // A process substitution and a FIFO holding a file render as the file does.
    let direct = metaray(
        &[
            "render",
            "--particles",
            "water.xyz",
            "-q",
            "-o",
            "direct.png",
        ],
        dir.path(),
    );
    assert!(direct.status.success(), "{}", stderr(&direct));
    let output = shell(
        "timeout 60 \"$M\" render --particles <(cat water.xyz) --format xyz -q -o piped.png",
        dir.path(),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let fifo = shell(
        "mkfifo f.xyz && (cat water.xyz > f.xyz &) && timeout 60 \"$M\" render --particles f.xyz -q -o fifo.png",
        dir.path(),
    );
    assert!(fifo.status.success(), "{}", stderr(&fifo));
    for name in ["piped.png", "fifo.png"] {
        assert_eq!(
            std::fs::read(dir.path().join(name)).unwrap(),
            std::fs::read(dir.path().join("direct.png")).unwrap(),
            "{name} differs from the file's picture"
        );
    }
}

#[test]
fn absurd_numbers_are_refused_up_front_naming_their_flag() {
    let csv = |d: &Path| write(d, "p.csv", "x,y,z\n0,0,0\n");
    let cases: [(&[&str], &str); 9] = [
        (
            &[
                "render",
                "--particles",
                "p.csv",
                "--particle-radius",
                "0.025",
                "--smoothing-length",
                "1e30",
                "-o",
                "x.png",
            ],
            "--smoothing-length 1e30",
        ),
        (
            &[
                "render",
                "--particles",
                "p.csv",
                "--particle-radius",
                "0.025",
                "--smoothing-length",
                "1000",
                "-o",
                "x.png",
            ],
            "--smoothing-length 1000",
        ),
        (
            &[
                "render",
                "--width",
                "32768",
                "--height",
                "32768",
                "--memory-budget",
                "10",
                "-o",
                "x.png",
            ],
            "memory budget",
        ),
        (
            &[
                "render",
                "--width",
                "32768",
                "--height",
                "32768",
                "--aov",
                "depth",
                "--memory-budget",
                "10",
                "-o",
                "x.pfm",
            ],
            "--width 32768",
        ),
        (
            &["render", "--threads", "10000", "-o", "x.png"],
            "--threads 10000: at most 1024",
        ),
        (
            &["render", "--threads", "100000", "-o", "x.png"],
            "--threads 100000",
        ),
        (&["render", "--width", "-1", "-o", "x.png"], "--width"),
        (
            &[
                "render", "--frames", "0..2", "--fps", "1e-40", "-o", "f{}.png",
            ],
            "--fps 1e-40",
        ),
        (
            &[
                "render",
                "--particles",
                "p.csv",
                "--particle-radius",
                "1e-38",
                "-o",
                "x.png",
            ],
            "--particle-radius 1e-38",
        ),
    ];
    for (args, needle) in cases {
        assert_bad_input(args, needle, csv);
    }
    assert_bad_input(
        &["render", "--particles", "", "-o", "x.png"],
        "--particles",
        none,
    );
}

#[test]
fn unwritable_outputs_are_refused_before_rendering() {
    let long = format!("{}.png", "f".repeat(252));
    for (path, needle) in [
        ("/proc/x.png", "/proc/x.png"),
        ("/sys/x.png", "/sys/x.png"),
        (long.as_str(), "too long"),
    ] {
        assert_bad_input(&["render", "-o", path], needle, none);
    }
    assert_bad_input(&["render", "s.toml"], "s.toml: [output] path", |d| {
        write(d, "s.toml", "[output]\npath = \"/proc/x.png\"\n")
    });
    // The longest legal name renders (its temporary is short).
    let dir = tempfile::tempdir().unwrap();
    let longest = format!("{}.png", "f".repeat(251));
    let output = metaray(
        &[
            "render", "--width", "16", "--height", "12", "-q", "-o", &longest,
        ],
        dir.path(),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(metaray::image::is_complete_frame(
        &dir.path().join(&longest)
    ));
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "a temporary stayed behind");
}

#[test]
fn errors_quote_at_most_a_short_escaped_piece_of_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let mut xyz = String::from("2\ncomment\nH 0 0 0\nH ");
    xyz.push_str(&"9".repeat(10_000_000));
    xyz.push_str("x 0 0\n");
    write(dir.path(), "long.xyz", &xyz);
    let mut vtk =
        b"# vtk DataFile Version 3.0\nbinary\nBINARY\nDATASET POLYDATA\nPOINTS 2 float\n".to_vec();
    vtk.extend(vec![0u8; 24]);
    vtk.extend(b"\nPOINT_DATA 2\nSCALARS radius float 1\nLOOKUP_TABLE default\n");
    vtk.extend(vec![0u8; 368_000]);
    std::fs::write(dir.path().join("nul.vtk"), vtk).unwrap();
    let mut bgeo = b"BgeoX".to_vec();
    bgeo.extend((0..1000).map(|i| (i % 251) as u8));
    std::fs::write(dir.path().join("raw.bgeo"), bgeo).unwrap();
    for file in ["long.xyz", "nul.vtk", "raw.bgeo"] {
        let output = metaray(
            &[
                "render",
                "--particles",
                file,
                "--radius",
                "0.5",
                "-o",
                "x.png",
            ],
            dir.path(),
        );
        let err = stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{file}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{file}: {err}");
        assert!(err.len() < 600, "{file}: {} bytes of error", err.len());
        assert!(!err.contains('\0'), "{file}: a NUL in the error");
        assert!(err.contains(file), "{file}: {err}");
    }
}

#[test]
fn a_nan_in_a_keyframe_names_the_file_and_line() {
    assert_bad_input(
        &["render", "s.toml", "--frames", "0..2", "-o", "f{}.png"],
        "s.toml:4",
        |d| {
            write(
                d,
                "s.toml",
                "[camera]\nfov = 30\n\n[[camera.keyframes]]\nframe = 0\nposition = [0, nan, 10]\nlook_at = [0, 0, 0]\n",
            )
        },
    );
}

#[test]
fn skip_existing_renders_empty_and_truncated_frames_again() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "render",
        "--frames",
        "0..3",
        "--width",
        "16",
        "--height",
        "12",
        "-q",
        "--skip-existing",
        "-o",
        "f_{}.png",
    ];
    let output = metaray(&args, dir.path());
    assert!(output.status.success(), "{}", stderr(&output));
    let whole = std::fs::read(dir.path().join("f_1.png")).unwrap();
    std::fs::write(dir.path().join("f_1.png"), b"").unwrap();
    std::fs::write(dir.path().join("f_2.png"), &whole[..whole.len() / 2]).unwrap();
    let kept = std::fs::metadata(dir.path().join("f_0.png"))
        .unwrap()
        .modified()
        .unwrap();
    let output = metaray(&args, dir.path());
    assert!(output.status.success(), "{}", stderr(&output));
    for n in 0..3 {
        assert!(
            metaray::image::is_complete_frame(&dir.path().join(format!("f_{n}.png"))),
            "frame {n}"
        );
    }
    let after = std::fs::metadata(dir.path().join("f_0.png"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(kept, after, "a whole frame was rendered again");
}
