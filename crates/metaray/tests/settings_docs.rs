//! The docs' flag and key tables and the Python stub's keywords are the settings table's: each
//! block between markers equals what `metaray settings` prints. `METARAY_BLESS=1` rewrites them.

use metaray::settings;
use std::path::Path;

/// The text between `start` and `end` in `text`, replaced by `wanted`; `None` when the markers
/// are missing.
fn replace_block(text: &str, start: &str, end: &str, wanted: &str) -> Option<(String, String)> {
    let a = text.find(start)? + start.len();
    let b = a + text[a..].find(end)?;
    let mut out = text[..a].to_string();
    out.push_str(wanted);
    out.push_str(&text[b..]);
    Some((text[a..b].to_string(), out))
}

fn check_blocks(path: &Path, blocks: &[(String, &str, String)]) {
    let mut text = std::fs::read_to_string(path).unwrap();
    let bless = std::env::var_os("METARAY_BLESS").is_some();
    let mut stale = Vec::new();
    for (start, end, wanted) in blocks {
        let (found, replaced) = replace_block(&text, start, end, wanted)
            .unwrap_or_else(|| panic!("{}: no block {start} … {end}", path.display()));
        if found != *wanted {
            stale.push(start.clone());
        }
        text = replaced;
    }
    if bless {
        std::fs::write(path, text).unwrap();
    } else {
        assert!(
            stale.is_empty(),
            "{}: {stale:?} differ from the settings table (METARAY_BLESS=1 rewrites them)",
            path.display()
        );
    }
}

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

#[test]
fn readme_flag_table_is_the_settings_table() {
    check_blocks(
        &root().join("README.md"),
        &[
            (
                "<!-- settings: flags -->\n".into(),
                "<!-- end settings -->",
                settings::flag_table(),
            ),
            (
                "<!-- particle formats -->\n".into(),
                "<!-- end particle formats -->",
                metaray::particles::formats_table(),
            ),
        ],
    );
}

#[test]
fn scene_format_key_tables_are_the_settings_table() {
    let mut blocks = vec![(
        "<!-- settings: keys top -->\n".to_string(),
        "<!-- end settings -->",
        settings::key_table(""),
    )];
    for section in settings::sections() {
        blocks.push((
            format!("<!-- settings: keys {section} -->\n"),
            "<!-- end settings -->",
            settings::key_table(section),
        ));
    }
    check_blocks(&root().join("docs/scene-format.md"), &blocks);
}

#[test]
fn python_stub_keywords_are_the_settings_table() {
    check_blocks(
        &root().join("python/metaray/__init__.pyi"),
        &[(
            "# settings: the lines below are the settings table's (`metaray settings pyi`)\n"
                .into(),
            "    # end of settings",
            settings::python_keywords(),
        )],
    );
}
