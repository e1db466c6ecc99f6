//! The gallery's commands keep working: `scripts/gallery.sh --small` runs every command of
//! docs/gallery.md at 96×72 and writes the same page, which must equal the committed one.

use std::path::Path;
use std::process::Command;

#[test]
fn the_gallery_commands_render_and_match_the_page() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let script = root.join("scripts/gallery.sh");
    if !script.is_file() {
        // A packaged crate has no repository around it.
        return;
    }
    // The viewer's entry needs a display: a desktop's, or Xvfb's through xvfb-run.
    let display = ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()));
    if !display && Command::new("xvfb-run").arg("--help").output().is_err() {
        assert!(
            std::env::var_os("METARAY_REQUIRE_DISPLAY").is_none(),
            "xvfb-run is missing (apt-get install xvfb xauth)"
        );
        eprintln!("skipped: no display and no xvfb-run for the viewer's picture");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let output = Command::new("bash")
        .arg(&script)
        .arg("--small")
        .arg(dir.path())
        .env("METARAY", env!("CARGO_BIN_EXE_metaray"))
        .output()
        .expect("run bash");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let page = std::fs::read_to_string(dir.path().join("gallery.md")).unwrap();
    let committed = std::fs::read_to_string(root.join("docs/gallery.md")).unwrap();
    assert_eq!(
        page, committed,
        "docs/gallery.md differs from what scripts/gallery.sh writes: run scripts/gallery.sh"
    );
    let pictures: Vec<&str> = page
        .lines()
        .filter_map(|line| line.strip_prefix("![")?.split("](gallery/").nth(1))
        .map(|rest| rest.trim_end_matches(')'))
        .collect();
    assert!(pictures.len() >= 9, "{pictures:?}");
    for picture in pictures {
        if picture.ends_with(".gif") {
            // The film clip: its frames rendered small (the GIF is made at full size only).
            let frames = std::fs::read_dir(dir.path().join("film"))
                .unwrap()
                .filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .file_name()
                        .to_string_lossy()
                        .ends_with(".png")
                })
                .count();
            assert_eq!(frames, 2, "the film's frames");
            let gif = std::fs::read(root.join("docs/gallery").join(picture)).unwrap();
            assert!(
                gif.starts_with(b"GIF89a"),
                "docs/gallery/{picture} is no GIF"
            );
            continue;
        }
        let small = image::open(dir.path().join(picture)).unwrap();
        assert_eq!((small.width(), small.height()), (96, 72), "{picture}");
        let full = image::image_dimensions(root.join("docs/gallery").join(picture))
            .unwrap_or_else(|e| panic!("docs/gallery/{picture}: {e}"));
        assert!(full.0 >= 640, "docs/gallery/{picture} is {full:?}");
    }
}
