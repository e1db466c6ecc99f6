//! Every particle reader on files the test writes (and the committed fixtures): what comes in,
//! and that malformed files fail with an error naming the file and what is wrong.

use glam::Vec3;
use metaray::particles::{
    bgeo, colormap::Colormap, format_of_path, read_particles, to_balls, Attribute, BallOptions,
    Particles,
};
use metaray::Error;
use std::io::Write;
use std::path::{Path, PathBuf};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

fn read(path: &Path) -> Particles {
    read_particles(path, None).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn assert_fails(path: &Path, needle: &str) {
    assert!(!needle.is_empty(), "say what the message must mention");
    let err = read_particles(path, None)
        .map(|p| p.positions.len())
        .expect_err("a malformed file must be refused");
    let message = err.to_string();
    assert!(err.is_bad_input(), "{message}");
    let name = path.file_name().unwrap().to_str().unwrap();
    assert!(message.contains(name), "{message} does not name {name}");
    assert!(
        message.contains(needle),
        "{message} does not mention {needle:?}"
    );
}

#[test]
fn ply_ascii_and_binary_keep_every_scalar() {
    let dir = tempfile::tempdir().unwrap();
    let header = |format: &str| {
        format!(
            "ply\nformat {format} 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n\
             property float radius\nproperty float density\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
        )
    };
    let ascii = format!(
        "{}0 1 2 0.5 1000 255 0 51\n3 4 5 0.25 998.5 0 255 0\n",
        header("ascii")
    );
    let mut binary = header("binary_little_endian").into_bytes();
    for (p, r, d, c) in [
        ([0f32, 1.0, 2.0], 0.5f32, 1000f32, [255u8, 0, 51]),
        ([3.0, 4.0, 5.0], 0.25, 998.5, [0, 255, 0]),
    ] {
        for v in p.iter().chain([r, d].iter()) {
            binary.extend_from_slice(&v.to_le_bytes());
        }
        binary.extend_from_slice(&c);
    }
    for path in [
        write(dir.path(), "a.ply", ascii.as_bytes()),
        write(dir.path(), "b.ply", &binary),
    ] {
        let p = read(&path);
        assert_eq!(
            p.positions,
            vec![Vec3::new(0.0, 1.0, 2.0), Vec3::new(3.0, 4.0, 5.0)]
        );
        assert_eq!(p.attribute("radius").unwrap().values, vec![0.5, 0.25]);
        assert_eq!(p.attribute("density").unwrap().values, vec![1000.0, 998.5]);
        let color = &p.attribute("color").unwrap().values;
        assert!((color[0] - 1.0).abs() < 1e-6 && (color[2] - 0.2).abs() < 1e-6 && color[4] == 1.0);
        let balls = to_balls(&path, &p, &BallOptions::default()).unwrap();
        assert_eq!(balls[1].support_radius, 0.25);
    }
    // Truncated binary data, a wrong count, a bad header and a NaN.
    let cut = write(dir.path(), "cut.ply", &binary[..binary.len() - 5]);
    assert_fails(&cut, "PLY");
    let wrong = ascii.replace("element vertex 2", "element vertex 3");
    assert_fails(&write(dir.path(), "count.ply", wrong.as_bytes()), "PLY");
    assert_fails(
        &write(
            dir.path(),
            "header.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float q\nbogus\n",
        ),
        "PLY",
    );
    let nan = ascii.replace("3 4 5", "3 nan 5");
    assert_fails(
        &write(dir.path(), "nan.ply", nan.as_bytes()),
        "not a readable PLY file",
    );
    let no_xyz = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float a\nend_header\n1\n";
    assert_fails(
        &write(dir.path(), "noxyz.ply", no_xyz.as_bytes()),
        "x, y and z",
    );
}

#[test]
fn vtk_legacy_and_xml_point_data() {
    let dir = tempfile::tempdir().unwrap();
    let legacy = "# vtk DataFile Version 3.0\nparticles\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 0 2 0\n\
                  POINT_DATA 3\nSCALARS density float 1\nLOOKUP_TABLE default\n1000 1001 1002\n\
                  VECTORS velocity float\n1 0 0 0 2 0 0 0 3\n";
    let path = write(dir.path(), "fluid_0001.vtk", legacy.as_bytes());
    let p = read(&path);
    assert_eq!(p.positions.len(), 3);
    assert_eq!(p.positions[2], Vec3::new(0.0, 2.0, 0.0));
    assert_eq!(
        p.attribute("density").unwrap().values,
        vec![1000.0, 1001.0, 1002.0]
    );
    let velocity = p.attribute("velocity").unwrap();
    assert_eq!((velocity.components, velocity.magnitude(2)), (3, 3.0));
    // Color by speed over the data's range: the slowest particle gets the map's start.
    let options = BallOptions {
        radius: Some(0.5),
        color_by: Some("velocity".into()),
        ..BallOptions::default()
    };
    let balls = to_balls(&path, &p, &options).unwrap();
    assert_eq!(balls[0].color, Colormap::Viridis.sample(0.0));
    assert_eq!(balls[2].color, Colormap::Viridis.sample(1.0));
    // No radius anywhere: a clear message that says how to give one.
    let err = to_balls(&path, &p, &BallOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("fluid_0001.vtk") && err.contains("--radius"),
        "{err}"
    );

    // XML UnstructuredGrid, as SPlisHSPlasH and DualSPHysics write it, through vtkio's writer.
    let xml = r#"<?xml version="1.0"?>
<VTKFile type="UnstructuredGrid" version="0.1" byte_order="LittleEndian">
  <UnstructuredGrid>
    <Piece NumberOfPoints="2" NumberOfCells="2">
      <Points>
        <DataArray type="Float32" NumberOfComponents="3" format="ascii">0 0 0 1 1 1</DataArray>
      </Points>
      <PointData>
        <DataArray type="Float32" Name="radius" format="ascii">0.5 0.75</DataArray>
      </PointData>
      <Cells>
        <DataArray type="Int32" Name="connectivity" format="ascii">0 1</DataArray>
        <DataArray type="Int32" Name="offsets" format="ascii">1 2</DataArray>
        <DataArray type="UInt8" Name="types" format="ascii">1 1</DataArray>
      </Cells>
    </Piece>
  </UnstructuredGrid>
</VTKFile>
"#;
    let path = write(dir.path(), "p.vtu", xml.as_bytes());
    let p = read(&path);
    assert_eq!(p.positions, vec![Vec3::ZERO, Vec3::ONE]);
    assert_eq!(p.attribute("radius").unwrap().values, vec![0.5, 0.75]);

    // An empty ASCII array makes vtkio index out of bounds: still only this file's error.
    let empty = xml.replace("0.5 0.75", "");
    assert_fails(&write(dir.path(), "empty.vtu", empty.as_bytes()), "VTK");
    assert_fails(
        &write(
            dir.path(),
            "bad.vtk",
            b"# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0\n",
        ),
        "VTK",
    );
    let short = legacy.replace("1000 1001 1002", "1000 1001");
    assert_fails(
        &write(dir.path(), "short.vtk", short.as_bytes()),
        "truncated: 2 of 3 values",
    );
}

#[test]
fn bgeo_plain_and_gzip_as_splishsplash_writes_them() {
    let dir = tempfile::tempdir().unwrap();
    let particles = Particles {
        positions: (0..50)
            .map(|i| Vec3::new(i as f32 * 0.1, (i % 7) as f32, 0.5))
            .collect(),
        attributes: vec![
            Attribute::scalar("id", (0..50).map(|i| i as f32).collect()),
            Attribute {
                name: "velocity".into(),
                components: 3,
                values: (0..150).map(|i| i as f32 * 0.01).collect(),
            },
        ],
        default_radius_scale: 1.0,
    };
    let bytes = bgeo::write(&particles);
    let plain = write(dir.path(), "ParticleData_Fluid_1.bgeo", &bytes);
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    gz.write_all(&bytes).unwrap();
    let zipped = write(
        dir.path(),
        "ParticleData_Fluid_2.bgeo.gz",
        &gz.finish().unwrap(),
    );
    for path in [&plain, &zipped] {
        assert_eq!(read(path), particles);
    }
    assert_eq!(format_of_path(&zipped).map(|f| f.name), Some("bgeo"));
    assert_fails(
        &write(dir.path(), "cut.bgeo", &bytes[..bytes.len() / 2]),
        "truncated",
    );
    assert_fails(
        &write(dir.path(), "junk.bgeo.gz", &[0x1f, 0x8b, 1, 2, 3]),
        "gzip",
    );
    let mut nan = bytes.clone();
    // The first point's x sits after the 41-byte header and both attribute definitions.
    let x_at = bytes.len() - (50 * (16 + 4 + 12) + 4 + 4 + 50 * 4 + 2);
    nan[x_at..x_at + 4].copy_from_slice(&f32::NAN.to_be_bytes());
    let err = read_particles(&write(dir.path(), "nan.bgeo", &nan), None).unwrap_err();
    assert!(matches!(err, Error::Particle { index: 0, .. }), "{err}");
}

#[test]
fn pdb_atoms_become_balls_by_element() {
    let dir = tempfile::tempdir().unwrap();
    let pdb = "\
ATOM      1  N   GLY A   1      11.104   6.134  -6.504  1.00  0.00           N
ATOM      2  CA  GLY A   1      11.639   6.071  -5.147  1.00  0.00           C
ATOM      3  O   GLY A   1      10.970   4.880  -3.400  1.00 12.50           O
END
";
    let path = write(dir.path(), "gly.pdb", pdb.as_bytes());
    let p = read(&path);
    assert_eq!(p.positions.len(), 3);
    assert!((p.positions[0] - Vec3::new(11.104, 6.134, -6.504)).length() < 1e-4);
    let radius = &p.attribute("radius").unwrap().values;
    assert!(radius.iter().all(|r| (1.0..2.5).contains(r)), "{radius:?}");
    assert_eq!(p.attribute("b_factor").unwrap().values[2], 12.5);
    let balls = to_balls(&path, &p, &BallOptions::default()).unwrap();
    assert!(
        (balls[0].support_radius - 2.0 * radius[0]).abs() < 1e-6,
        "radius scale 2 by default"
    );
    assert_ne!(balls[0].color, balls[2].color, "N and O differ in color");
    assert_fails(
        &write(dir.path(), "empty.pdb", b"REMARK nothing here\nEND\n"),
        "PDB",
    );
    // Compressed: the same atoms; a decompression bomb (a few hundred KB that inflate to
    // 300 MB of blank lines) is this file's error, decompressed no further than its bound.
    let gz = |text: &[u8]| {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        e.write_all(text).unwrap();
        e.finish().unwrap()
    };
    let packed = read(&write(dir.path(), "gly.pdb.gz", &gz(pdb.as_bytes())));
    assert_eq!(packed.positions, p.positions);
    let mut bomb = pdb.as_bytes().to_vec();
    bomb.resize(300 << 20, b' ');
    assert_fails(
        &write(dir.path(), "bomb.pdb.gz", &gz(&bomb)),
        "decompresses to more than",
    );
}

#[test]
fn unknown_extensions_and_radius_rules() {
    let dir = tempfile::tempdir().unwrap();
    assert_fails(&write(dir.path(), "points.asc", b"1 2 3\n"), "--format");
    let path = write(
        dir.path(),
        "p.csv",
        b"x,y,z,radius,Density,label\n0,0,0,2,1000.5,a\n",
    );
    let p = read(&path);
    // Other numeric columns are kept by name for --color-by; text columns are not.
    assert_eq!(p.attribute("density").unwrap().values, vec![1000.5]);
    assert!(p.attribute("label").is_none());
    let scaled = to_balls(
        &path,
        &p,
        &BallOptions {
            radius_scale: Some(1.5),
            ..BallOptions::default()
        },
    )
    .unwrap();
    assert_eq!(scaled[0].support_radius, 3.0);
    let err = to_balls(
        &path,
        &p,
        &BallOptions {
            radius_attr: Some("size".into()),
            ..BallOptions::default()
        },
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("no attribute 'size'") && err.to_string().contains("radius"),
        "{err}"
    );
    let negative = Particles {
        positions: vec![Vec3::ZERO],
        attributes: vec![Attribute::scalar("radius", vec![-1.0])],
        default_radius_scale: 1.0,
    };
    let err = to_balls(&path, &negative, &BallOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("particle 0") && err.contains("radius"),
        "{err}"
    );
}

/// The committed fixtures in examples/, made by this generator: a splash of SPH-like particles
/// (BGEO, gzip, attributes `id` and `velocity`, no radius: render with `--radius`), a point cloud
/// (binary PLY with radius and colors), a fluid column (legacy VTK with velocity and density)
/// and a small water cluster (PDB). `METARAY_REFRESH_FIXTURES=1 cargo test -p metaray --test
/// readers` rewrites them; otherwise the test checks that they are what the generator makes.
#[test]
fn committed_fixtures_match_their_generator() {
    use metaray::random::SplitMix64;
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let mut rng = SplitMix64(2009);
    // Splash: a ring of particles thrown up and out.
    let n = 600;
    let mut positions = Vec::new();
    let mut velocity = Vec::new();
    for i in 0..n {
        let angle = i as f32 / n as f32 * std::f32::consts::TAU * 7.0;
        let r = 1.0 + 0.6 * rng.next_f32();
        let h = rng.next_f32() * 1.5 * (1.0 + (angle * 0.5).sin().abs());
        positions.push(Vec3::new(r * angle.cos(), h, r * angle.sin()));
        velocity.extend([angle.cos() * 0.8, 2.0 - h, angle.sin() * 0.8]);
    }
    let splash = Particles {
        positions,
        attributes: vec![
            Attribute::scalar("id", (0..n).map(|i| i as f32).collect()),
            Attribute {
                name: "velocity".into(),
                components: 3,
                values: velocity,
            },
        ],
        default_radius_scale: 1.0,
    };
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    gz.write_all(&bgeo::write(&splash)).unwrap();
    // The gzip header carries no time stamp with GzEncoder::new, so the bytes are stable.
    let bgeo_bytes = gz.finish().unwrap();

    let mut ply = b"ply\nformat binary_little_endian 1.0\ncomment metaray fixture: a point cloud\nelement vertex 300\n\
property float x\nproperty float y\nproperty float z\nproperty float radius\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
        .to_vec();
    for i in 0..300 {
        let t = i as f32 / 300.0;
        let p = [
            (t * 25.0).cos() * (1.0 + t),
            t * 3.0,
            (t * 25.0).sin() * (1.0 + t),
            0.35 + 0.2 * rng.next_f32(),
        ];
        for v in p {
            ply.extend_from_slice(&v.to_le_bytes());
        }
        ply.extend_from_slice(&[(255.0 * t) as u8, 120, (255.0 * (1.0 - t)) as u8]);
    }

    let mut vtk = String::from(
        "# vtk DataFile Version 3.0\nmetaray fixture: a fluid column\nASCII\nDATASET POLYDATA\n",
    );
    let columns: Vec<[f32; 3]> = (0..8)
        .flat_map(|x| {
            (0..12).flat_map(move |y| {
                (0..3).map(move |z| [x as f32 * 0.3, y as f32 * 0.3, z as f32 * 0.3])
            })
        })
        .collect();
    vtk += &format!("POINTS {} float\n", columns.len());
    for p in &columns {
        vtk += &format!("{} {} {}\n", p[0], p[1], p[2]);
    }
    vtk += &format!(
        "POINT_DATA {}\nSCALARS density float 1\nLOOKUP_TABLE default\n",
        columns.len()
    );
    for p in &columns {
        vtk += &format!("{}\n", 1000.0 + 30.0 * (3.6 - p[1]));
    }
    vtk += "VECTORS velocity float\n";
    for p in &columns {
        vtk += &format!("{} {} 0\n", 0.2 * p[1], -0.1 * p[0]);
    }

    let mut pdb = String::from("REMARK   1 metaray fixture: a cluster of water molecules\n");
    let mut serial = 1;
    for m in 0..12 {
        let o = Vec3::new(
            (m % 4) as f32 * 3.1,
            (m / 4) as f32 * 3.0,
            (m % 3) as f32 * 1.4,
        );
        for (name, element, offset) in [
            ("O", "O", Vec3::ZERO),
            ("H1", "H", Vec3::new(0.96, 0.0, 0.0)),
            ("H2", "H", Vec3::new(-0.24, 0.93, 0.0)),
        ] {
            let p = o + offset;
            pdb += &format!(
                "HETATM{serial:>5} {name:<4} HOH A{:>4}    {:>8.3}{:>8.3}{:>8.3}  1.00  0.00          {element:>2}\n",
                m + 1,
                p.x,
                p.y,
                p.z
            );
            serial += 1;
        }
    }
    pdb += "END\n";

    let fixtures: [(&str, Vec<u8>); 4] = [
        ("splash.bgeo.gz", bgeo_bytes),
        ("cloud.ply", ply),
        ("column.vtk", vtk.into_bytes()),
        ("water.pdb", pdb.into_bytes()),
    ];
    for (name, bytes) in fixtures {
        let path = examples.join(name);
        if std::env::var_os("METARAY_REFRESH_FIXTURES").is_some() {
            std::fs::write(&path, &bytes).unwrap();
        }
        let committed = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(
            committed, bytes,
            "{name} differs from its generator (METARAY_REFRESH_FIXTURES=1 rewrites it)"
        );
        let particles = read(&path);
        assert!(!particles.positions.is_empty(), "{name}");
        let options = BallOptions {
            radius: Some(0.25),
            ..BallOptions::default()
        };
        assert_eq!(
            to_balls(&path, &particles, &options).unwrap().len(),
            particles.positions.len()
        );
    }
}

/// Regression: spreadsheet programs start UTF-8 CSV files with a byte-order mark, which was read
/// as part of the first column's name ("missing column 'x'").
#[test]
fn csv_with_a_byte_order_mark_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("excel.csv");
    std::fs::write(&path, "\u{feff}x,y,z,radius\n0,0,0,1\n1,2,3,0.5\n").unwrap();
    let particles = read_particles(&path, None).unwrap();
    assert_eq!(particles.positions.len(), 2);
}

/// ParaView's appended, base64, zlib-compressed VTU: our XML reader gives what vtkio gives.
#[test]
fn paraview_vtu_reads_as_vtkio_reads_it() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/fluid_encoded_250_particles.vtu");
    let ours = metaray::particles::vtk_xml::read(&path).unwrap();
    assert_eq!(ours.positions.len(), 250);
    assert_same_as_vtkio(&ours, &path);
}

/// `ours` holds the points and every point-data array vtkio reads from `path`.
fn assert_same_as_vtkio(ours: &Particles, path: &Path) {
    let theirs = metaray::particles::vtkio_reference::read(path).unwrap();
    assert_eq!(ours.positions, theirs.positions, "{}", path.display());
    for a in &theirs.attributes {
        let b = ours
            .attribute(&a.name)
            .unwrap_or_else(|| panic!("{}: no {}", path.display(), a.name));
        assert_eq!(
            (b.components, &b.values),
            (a.components, &a.values),
            "{}",
            a.name
        );
    }
}

/// Raw appended data, VTK 9's default (vtkio cannot read it): uncompressed and zlib blocks.
#[test]
fn raw_appended_vtu_as_vtk_9_writes_it_reads() {
    use metaray::particles::{vtk_xml, Attribute, Particles};
    let dir = tempfile::tempdir().unwrap();
    let particles = Particles {
        positions: vec![
            glam::Vec3::new(0.0, 1.0, 2.0),
            glam::Vec3::new(-1.0, 0.5, 3.0),
        ],
        attributes: vec![Attribute::scalar("radius", vec![0.5, 0.7])],
        default_radius_scale: 1.0,
    };
    for (name, block) in [("raw.vtu", None), ("raw_zlib.vtu", Some(16))] {
        let path = dir.path().join(name);
        std::fs::write(&path, vtk_xml::write(&particles, "raw", block)).unwrap();
        assert!(
            metaray::particles::vtkio_reference::read(&path).is_err() || block.is_some(),
            "vtkio reads raw now?"
        );
        let read = read_particles(&path, None).unwrap();
        assert_eq!(read.positions, particles.positions, "{name}");
        assert_eq!(read.attribute("radius").unwrap().values, vec![0.5, 0.7]);
    }
}

/// The legacy reader against vtkio on the real SPlisHSPlasH file (binary, big-endian, 4.1) and
/// the committed ASCII fixture; and the cases vtkio could not read or aborted on.
#[test]
fn legacy_vtk_reads_as_vtkio_and_past_it() {
    use metaray::particles::{vtk_legacy, vtkio_reference as vtk};
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    for path in [
        data.join("tests/data/ParticleData_Fluid_5.vtk"),
        data.join("examples/column.vtk"),
    ] {
        assert_same_as_vtkio(&vtk_legacy::read(&path).unwrap(), &path);
    }
    let dir = tempfile::tempdir().unwrap();
    // VTK 9's 5.1 layout: CELLS with OFFSETS and CONNECTIVITY (vtkio: "Parse error: Alt").
    let v51 = "# vtk DataFile Version 5.1\nvtk output\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 3 float\n\
               0 0 0 1 0 0 0 1 0\nMETADATA\nINFORMATION 0\n\nCELLS 4 3\nOFFSETS vtktypeint64\n0 1 2 3\n\
               CONNECTIVITY vtktypeint64\n0 1 2\nCELL_TYPES 3\n1\n1\n1\n\nPOINT_DATA 3\n\
               SCALARS radius float\nLOOKUP_TABLE default\n0.5 0.6 0.7\n";
    let path = write(dir.path(), "v51.vtk", v51.as_bytes());
    assert!(vtk::read(&path).is_err(), "vtkio reads 5.1 now?");
    let p = read_particles(&path, None).unwrap();
    assert_eq!(p.positions.len(), 3);
    assert_eq!(p.attribute("radius").unwrap().values, vec![0.5, 0.6, 0.7]);
    // Regression: an 85-byte file announcing 4 000 000 000 points aborted inside vtkio.
    let huge = b"# vtk DataFile Version 3.0\nx\nBINARY\nDATASET POLYDATA\nPOINTS 4000000000 float\n\0\0\0\0";
    assert_fails(
        &write(dir.path(), "huge.vtk", huge),
        "truncated: 12000000000 values",
    );
}

/// An XYZ trajectory's frames, found by their count lines and read one at a time; errors name
/// the file's line numbers.
#[test]
fn xyz_trajectories_have_one_part_per_frame() {
    use metaray::particles::{file_parts, read_particles_part};
    let dir = tempfile::tempdir().unwrap();
    let text =
        "2\nfirst\nO 0 0 0\nH 1 0 0\n3\nsecond\nO 0 0 1\nH 1 0 1\nH 0 1 1\n1\nthird\nO 0 0 x\n";
    let path = write(dir.path(), "run.xyz", text.as_bytes());
    let parts = file_parts(&path, None).unwrap();
    assert_eq!(parts.len(), 3);
    assert_eq!(parts[1].first_line, 5);
    let second = read_particles_part(&path, None, &parts[1]).unwrap();
    assert_eq!(second.positions.len(), 3);
    assert_eq!(second.positions[2], Vec3::new(0.0, 1.0, 1.0));
    let err = read_particles_part(&path, None, &parts[2])
        .unwrap_err()
        .to_string();
    assert!(err.contains("run.xyz:12"), "{err}");
    // One frame: no parts, the file reads as before.
    let one = write(dir.path(), "one.xyz", b"1\nx\nO 0 0 0\n");
    assert!(file_parts(&one, None).unwrap().is_empty());
}

/// A PDB file of several models (an NMR ensemble, MD snapshots): one part per model, each read
/// as a PDB of its own; one model is no trajectory.
#[test]
fn pdb_models_are_parts() {
    use metaray::particles::{file_parts, read_particles_part};
    let dir = tempfile::tempdir().unwrap();
    let atom = |serial: u32, x: f32| {
        format!(
            "ATOM  {serial:>5}  CA  GLY A   1    {x:>8.3}   6.071  -5.147  1.00  0.00           C\n"
        )
    };
    let text = format!(
        "HEADER    TEST\nMODEL        1\n{}{}ENDMDL\nMODEL        2\n{}{}ENDMDL\nEND\n",
        atom(1, 1.0),
        atom(2, 2.0),
        atom(1, 5.0),
        atom(2, 6.0)
    );
    let path = write(dir.path(), "ensemble.pdb", text.as_bytes());
    let parts = file_parts(&path, None).unwrap();
    assert_eq!(parts.len(), 2);
    let second = read_particles_part(&path, None, &parts[1]).unwrap();
    assert_eq!(second.positions.len(), 2);
    assert!(
        (second.positions[0].x - 5.0).abs() < 1e-4,
        "{:?}",
        second.positions
    );
    let first = read_particles_part(&path, None, &parts[0]).unwrap();
    assert!((first.positions[1].x - 2.0).abs() < 1e-4);
    let single = format!("MODEL        1\n{}ENDMDL\nEND\n", atom(1, 1.0));
    let one = write(dir.path(), "one.pdb", single.as_bytes());
    assert!(file_parts(&one, None).unwrap().is_empty());
    assert_eq!(read(&one).positions.len(), 1);
}

/// An mmCIF ensemble as the wwPDB writes it: one `_atom_site` loop, atom ids running on across
/// models, the model in `pdbx_PDB_model_num`, quoted atom names among the values.
fn mmcif_ensemble(models: &[u32]) -> String {
    let columns = "group_PDB id type_symbol label_atom_id label_alt_id label_comp_id label_asym_id \
                   label_entity_id label_seq_id pdbx_PDB_ins_code Cartn_x Cartn_y Cartn_z occupancy \
                   B_iso_or_equiv pdbx_formal_charge auth_seq_id auth_comp_id auth_asym_id \
                   auth_atom_id pdbx_PDB_model_num";
    let mut text = String::from("data_TEST\n#\n_entry.id TEST\n#\nloop_\n");
    for column in columns.split_whitespace() {
        text += &format!("_atom_site.{column}\n");
    }
    let mut id = 1;
    for &model in models {
        for (i, (element, name)) in [("N", "N"), ("C", "\"C5'\""), ("O", "O5'")]
            .iter()
            .enumerate()
        {
            let x = 10.0 * model as f32 + 1.5 * i as f32;
            text += &format!(
                "ATOM {id} {element} {name} . GLY A 1 1 ? {x:.3} 6.071 -5.147 1.00 {model}.00 ? 1 GLY A {name} {model}\n"
            );
            id += 1;
        }
    }
    text + "#\n_atom_site_anisotrop.id 1\n#\n"
}

#[test]
fn mmcif_models_are_parts() {
    use metaray::particles::{file_parts, read_particles_part};
    let dir = tempfile::tempdir().unwrap();
    let path = write(
        dir.path(),
        "ensemble.cif",
        mmcif_ensemble(&[1, 2, 3]).as_bytes(),
    );
    let parts = file_parts(&path, None).unwrap();
    assert_eq!(parts.len(), 3);
    for (index, part) in parts.iter().enumerate() {
        assert_eq!(part.time, index as f32);
        let model = read_particles_part(&path, None, part).unwrap();
        let x: Vec<f32> = model.positions.iter().map(|p| p.x).collect();
        let expected = 10.0 * (index + 1) as f32;
        assert_eq!(x.len(), 3, "model {index}: {x:?}");
        assert!(
            (x[0] - expected).abs() < 1e-4 && (x[2] - expected - 3.0).abs() < 1e-4,
            "{x:?}"
        );
        let b = model
            .attributes
            .iter()
            .find(|a| a.name == "b_factor")
            .unwrap();
        assert!(
            (b.values[1] - (index + 1) as f32).abs() < 1e-4,
            "{:?}",
            b.values
        );
    }
    // Read whole, the file gives its first model.
    assert_eq!(read(&path).positions.len(), 3);
    // One model, or models whose rows interleave: read whole, no parts.
    let one = write(dir.path(), "one.cif", mmcif_ensemble(&[1]).as_bytes());
    assert!(file_parts(&one, None).unwrap().is_empty());
    let interleaved = write(
        dir.path(),
        "mixed.cif",
        mmcif_ensemble(&[1, 2, 1]).as_bytes(),
    );
    assert!(file_parts(&interleaved, None).unwrap().is_empty());
}

/// NMR ensembles as the wwPDB distributes them: every model a frame, read whole the first model.
#[test]
fn real_nmr_ensembles_are_trajectories() {
    use metaray::particles::{file_parts, read_particles_part};
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data");
    // 1LCD.pdb ends with CONECT and MASTER records that count the whole file, and its models
    // hold different numbers of atoms (counted with awk between MODEL and ENDMDL).
    for (name, atoms) in [
        ("1LCD.pdb", vec![1137, 1125, 1122]),
        ("2BEG.cif", vec![1855; 10]),
    ] {
        let path = data.join(name);
        let parts = file_parts(&path, None).unwrap();
        let models = parts.len();
        let frames: Vec<Particles> = parts
            .iter()
            .map(|part| read_particles_part(&path, None, part).unwrap())
            .collect();
        let counts: Vec<usize> = frames.iter().map(|f| f.positions.len()).collect();
        assert_eq!(counts, atoms, "{name}");
        let whole = read(&path);
        assert_eq!(whole.positions, frames[0].positions, "{name}");
        // The models differ: an ensemble, not one model read again.
        assert_ne!(frames[0].positions, frames[models - 1].positions, "{name}");
    }
    let crystal = data.join("1A8O.pdb");
    assert!(file_parts(&crystal, None).unwrap().is_empty());
    assert_eq!(read(&crystal).positions.len(), 644);
}
