//! Particle sequences, collections and trajectories end to end: frames by number, resuming,
//! bad frames reported by name, ranges rendered apart.

mod common;

use common::{assert_bad_input, metaray, metaray_ok, stderr, write};
use std::path::Path;

#[test]
fn particle_sequences_resume_and_report_bad_frames_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("sim")).unwrap();
    let frame = |k: usize| {
        format!(
            "# vtk DataFile Version 3.0\nf\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 0 {k} 0\n\
             POINT_DATA 3\nSCALARS radius float 1\nLOOKUP_TABLE default\n1 1 1\n"
        )
    };
    // Numbered 1, 2, 10: sorted numerically, not as text.
    for k in [1, 2, 10] {
        write(d, &format!("sim/fluid_{k}.vtk"), &frame(k));
    }
    let run = |extra: &[&str]| {
        let mut args = vec![
            "render",
            "--particles",
            "sim/fluid_{}.vtk",
            "--backend",
            "cpu",
            "--width",
            "32",
            "--height",
            "24",
            "-q",
            "-o",
            "out/f_{:04}.png",
        ];
        args.extend_from_slice(extra);
        metaray(&args, d)
    };
    let output = run(&[]);
    assert!(output.status.success(), "{}", stderr(&output));
    let names = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d.join("out"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(d), ["f_0001.png", "f_0002.png", "f_0010.png"]);
    assert!(stderr(&output).contains("summary: frames=3 "));

    // Resume: frames on disk are left alone, a deleted one is rendered again.
    let kept = std::fs::metadata(d.join("out/f_0001.png"))
        .unwrap()
        .modified()
        .unwrap();
    std::fs::remove_file(d.join("out/f_0002.png")).unwrap();
    let output = run(&["--skip-existing"]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("frames=1 existing=2"),
        "{}",
        stderr(&output)
    );
    assert_eq!(
        std::fs::metadata(d.join("out/f_0001.png"))
            .unwrap()
            .modified()
            .unwrap(),
        kept
    );

    // A corrupt middle frame: named; --on-error skip renders the others and exits 2.
    write(
        d,
        "sim/fluid_2.vtk",
        "# vtk DataFile Version 3.0\nf\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0\n",
    );
    std::fs::remove_dir_all(d.join("out")).unwrap();
    let output = run(&["--on-error", "skip"]);
    let err = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{err}");
    assert!(
        err.contains("fluid_2.vtk") && err.contains("1 of 3 frames skipped"),
        "{err}"
    );
    assert_eq!(names(d), ["f_0001.png", "f_0010.png"]);
    // Stopping at it keeps what was written before.
    std::fs::remove_dir_all(d.join("out")).unwrap();
    let output = run(&[]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr(&output).contains("fluid_2.vtk"));
    assert_eq!(names(d), ["f_0001.png"]);
    // --frames selects by file number; a number in the range without a file is a missing frame.
    std::fs::remove_dir_all(d.join("out")).unwrap();
    let output = run(&["--frames", "10..11"]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(names(d), ["f_0010.png"]);
    let output = run(&["--frames", "9..11", "--on-error", "skip"]);
    let err = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{err}");
    assert!(
        err.contains("frame 9: no file") && err.contains("fluid_9.vtk"),
        "{err}"
    );
}

/// A scene file's material color holds for every frame of a particle sequence, not only the
/// first.
#[test]
fn sequences_keep_the_scene_files_ball_color_on_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let balls = "x,y,z,radius\n0,1,0,2\n1.2,1.5,0,2\n";
    write(d, "f_1.csv", balls);
    write(d, "f_2.csv", balls);
    write(
        d,
        "red.toml",
        "[particles]\nfile = \"f_{}.csv\"\n[material]\ncolor = [0.9, 0.1, 0.1]\n",
    );
    let base = [
        "render",
        "red.toml",
        "--width",
        "40",
        "--height",
        "30",
        "-q",
        "--backend",
        "cpu",
    ];
    let run = |extra: &[&str]| {
        metaray_ok(&base, extra, d);
    };
    run(&["-o", "seq_{}.png"]);
    run(&["--particles", "f_2.csv", "-o", "single.png"]);
    let read = |name: &str| image::open(d.join(name)).unwrap().to_rgb8().into_raw();
    assert!(
        read("seq_2.png") == read("single.png"),
        "frame 2 lost the material color"
    );
    assert!(read("seq_1.png") == read("seq_2.png"));
}

/// A range of a sequence, rendered apart (a Slurm array task, a Dask task), frames the camera
/// from the sequence's first file as the whole run does, so the chunks do not jump.
#[test]
fn a_range_of_a_sequence_matches_the_same_frames_of_the_whole_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for n in 0..4 {
        let spread = 1.0 + n as f32;
        write(
            d,
            &format!("g_{n}.csv"),
            &format!("x,y,z,radius\n0,0,0,1.5\n{spread},0.5,0,1.5\n0,{spread},0,1.5\n"),
        );
    }
    let base = [
        "render",
        "--particles",
        "g_{}.csv",
        "--backend",
        "cpu",
        "-q",
        "--width",
        "40",
        "--height",
        "30",
    ];
    let run = |extra: &[&str]| {
        metaray_ok(&base, extra, d);
    };
    run(&["-o", "all_{}.png"]);
    run(&["--frames", "2..4", "-o", "part_{}.png"]);
    let read = |name: &str| std::fs::read(d.join(name)).unwrap();
    for n in [2, 3] {
        assert!(
            read(&format!("all_{n}.png")) == read(&format!("part_{n}.png")),
            "frame {n} of the range differs from the whole run's"
        );
    }
}

/// A ParaView collection is a sequence: its datasets in timestep order are frames 0, 1, …; a
/// range of it matches the whole run's frames.
#[test]
fn paraview_collections_render_as_sequences() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("data")).unwrap();
    for (name, spread) in [("late.csv", 3.0), ("early.csv", 1.0), ("middle.csv", 2.0)] {
        write(
            &d.join("data"),
            name,
            &format!("x,y,z,radius\n0,0,0,1.5\n{spread},0.5,0,1.5\n"),
        );
    }
    write(
        d,
        "run.pvd",
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n\
         <DataSet timestep=\"0.2\" part=\"0\" file=\"data/late.csv\"/>\n\
         <DataSet timestep=\"0\" part=\"0\" file=\"data/early.csv\"/>\n\
         <DataSet timestep=\"0.1\" part=\"0\" file=\"data/middle.csv\"/>\n</Collection>\n</VTKFile>\n",
    );
    let base = [
        "render",
        "--particles",
        "run.pvd",
        "--backend",
        "cpu",
        "--width",
        "40",
        "--height",
        "30",
    ];
    let run = |extra: &[&str]| metaray_ok(&base, extra, d);
    assert!(run(&["-o", "all_{}.png"]).contains("summary: frames=3 "));
    run(&["--frames", "1..2", "-o", "part_{}.png"]);
    let read = |name: &str| std::fs::read(d.join(name)).unwrap();
    assert!(read("all_1.png") == read("part_1.png"));
    assert!(
        read("all_0.png") != read("all_2.png"),
        "the frames did not follow the files"
    );
    // Frame 0 is the earliest timestep's file.
    let output = metaray(
        &[
            "render",
            "--particles",
            "data/early.csv",
            "--backend",
            "cpu",
            "--width",
            "40",
            "--height",
            "30",
            "-o",
            "early.png",
        ],
        d,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let single = image::open(d.join("early.png")).unwrap().to_rgb8();
    let first = image::open(d.join("all_0.png")).unwrap().to_rgb8();
    assert!(single == first, "frame 0 is not the earliest dataset");
}

/// A LAMMPS dump of several timesteps is a trajectory: one frame per timestep, `--frames`
/// picks among them, and frame 0 is the first timestep as a file of its own renders it.
#[test]
fn multi_timestep_dumps_render_as_trajectories() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let step = |t: u32, spread: f32| {
        format!(
            "ITEM: TIMESTEP\n{t}\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n-5 5\n-5 5\n-5 5\n\
             ITEM: ATOMS id type x y z\n1 1 0 0 0\n2 1 {spread} 0.5 0\n"
        )
    };
    let all: String = [(0, 1.0), (100, 2.0), (200, 3.0)]
        .iter()
        .map(|&(t, s)| step(t, s))
        .collect();
    write(d, "melt.lammpstrj", &all);
    write(d, "first.lammpstrj", &step(0, 1.0));
    let base = |file: &str| -> Vec<String> {
        [
            "render",
            "--particles",
            file,
            "--radius",
            "1.5",
            "--backend",
            "cpu",
            "--width",
            "40",
            "--height",
            "30",
        ]
        .map(String::from)
        .to_vec()
    };
    let run = |file: &str, extra: &[&str]| {
        let args = base(file);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        metaray_ok(&args, extra, d)
    };
    assert!(run("melt.lammpstrj", &["-o", "all_{}.png"]).contains("summary: frames=3 "));
    run("melt.lammpstrj", &["--frames", "1..2", "-o", "part_{}.png"]);
    run("first.lammpstrj", &["-o", "first.png"]);
    let read = |name: &str| std::fs::read(d.join(name)).unwrap();
    assert!(read("all_1.png") == read("part_1.png"));
    assert!(!d.join("part_2.png").exists() && !d.join("part_0.png").exists());
    assert!(
        read("all_0.png") != read("all_2.png"),
        "frames did not follow the timesteps"
    );
    let single = image::open(d.join("first.png")).unwrap().to_rgb8();
    let first = image::open(d.join("all_0.png")).unwrap().to_rgb8();
    assert!(single == first, "frame 0 is not the first timestep");
    // A range past the timesteps names how many there are.
    assert_bad_input(
        &[
            "render",
            "--particles",
            "melt.lammpstrj",
            "--radius",
            "1.5",
            "--frames",
            "5..9",
            "-o",
            "f_{}.png",
        ],
        "has 3 frames",
        |p| write(p, "melt.lammpstrj", &all),
    );
}
