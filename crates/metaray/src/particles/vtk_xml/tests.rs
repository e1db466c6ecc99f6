//! The VTK XML reader's unit tests.

use super::*;

fn sample() -> Particles {
    Particles {
        positions: (0..50)
            .map(|i| Vec3::new(i as f32 * 0.1, (i % 7) as f32, -(i as f32)))
            .collect(),
        attributes: vec![
            Attribute::scalar("radius", (0..50).map(|i| 0.5 + i as f32 * 0.01).collect()),
            Attribute {
                name: "velocity".into(),
                components: 3,
                values: (0..150).map(|i| i as f32 * 0.5).collect(),
            },
        ],
        default_radius_scale: 1.0,
    }
}

#[test]
fn every_encoding_and_compression_as_vtk_9_writes_them_round_trips() {
    for encoding in ["raw", "base64"] {
        for block in [None, Some(64), Some(1 << 15)] {
            let bytes = write(&sample(), encoding, block);
            assert_eq!(parse(&bytes).unwrap(), sample(), "{encoding} {block:?}");
        }
    }
}

#[test]
fn truncations_and_bad_sizes_are_errors_not_panics() {
    for encoding in ["raw", "base64"] {
        for block in [None, Some(64)] {
            let bytes = write(&sample(), encoding, block);
            let xml_end = find(&bytes, b"_").unwrap();
            for cut in (xml_end..bytes.len() - 30).step_by(7) {
                assert!(
                    parse(&bytes[..cut]).is_err(),
                    "{encoding} {block:?} cut at {cut}"
                );
            }
            // More points than the arrays hold: refused, not read short.
            let mut longer = bytes.clone();
            let at = find(&bytes, b"NumberOfPoints=\"50\"").unwrap();
            longer[at..at + 19].copy_from_slice(b"NumberOfPoints=\"51\"");
            let err = parse(&longer).unwrap_err();
            assert!(err.contains("where its shape needs"), "{err}");
        }
    }
}

/// Regression: a small zlib file announcing gigabytes (a bomb) is refused from its header,
/// before anything is decompressed or allocated.
#[test]
fn a_compression_bomb_is_refused_from_its_header() {
    let layout = Layout {
        big_endian: false,
        header_64: true,
        compressor: Some("vtkZLibDataCompressor".into()),
    };
    let mut header = Vec::new();
    for v in [1u64, 1 << 30, 0, 100] {
        header.extend(v.to_le_bytes());
    }
    header.resize(header.len() + 100, 0);
    let err = read_block(&header, &layout, 1 << 30).unwrap_err();
    assert!(err.contains("not a real compression ratio"), "{err}");
}
