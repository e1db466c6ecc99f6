//! The library's modules point one way: each uses only modules below it in [`LAYERS`]. Read
//! from the source: every `crate::name` outside comments and unit tests.

use std::path::Path;

/// The library's top-level modules, lowest first; docs/design.md draws the same order.
const LAYERS: &[&str] = &[
    "error",
    "budget",
    "input",
    "counts",
    "geometry",
    "kernel",
    "model",
    "random",
    "camera",
    "light",
    "shading",
    "sequence",
    "frame",
    "denoise",
    "bvh",
    "trace",
    "image",
    "scene",
    "particles",
    "integrator",
    "render",
    "settings",
    "scene_file",
    "job",
    "backend",
    // The tests' and benches' helpers (the `testing` feature): above everything, and used by
    // no module of the renderer.
    "testing",
];

/// The top-level module of a source file (`bvh/build.rs` is `bvh`).
fn module_of(relative: &Path) -> String {
    let first = relative.components().next().unwrap();
    let name = first.as_os_str().to_string_lossy();
    name.trim_end_matches(".rs").to_string()
}

/// The `crate::name` references of `text` outside comments and `#[cfg(test)]` code, with the
/// line each is on: a path (`crate::job::X`) names one module, a group (`crate::{job, backend::Y}`,
/// over several lines too) each of its members.
fn references(text: &str) -> Vec<(usize, String)> {
    // The code, comments cut, up to the unit tests.
    let mut code = String::new();
    let mut line_of = Vec::new();
    for (number, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("#[cfg(test)]") {
            break;
        }
        let kept = line.split("//").next().unwrap_or("");
        line_of.extend(std::iter::repeat_n(number + 1, kept.len() + 1));
        code.push_str(kept);
        code.push('\n');
    }
    let identifier = |from: &str| -> String {
        from.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(found) = code[at..].find("crate::") {
        let start = at + found + "crate::".len();
        at = start;
        let rest = &code[start..];
        if !rest.starts_with('{') {
            out.push((line_of[start], identifier(rest)));
            continue;
        }
        // A group: the first name of each member at depth one.
        let mut depth = 0;
        let mut member_start = true;
        for (offset, c) in rest.char_indices() {
            match c {
                '{' => {
                    depth += 1;
                    member_start = depth == 1;
                    continue;
                }
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        break;
                    }
                }
                ',' if depth == 1 => {
                    member_start = true;
                    continue;
                }
                c if c.is_whitespace() => continue,
                _ => {}
            }
            if member_start && depth == 1 {
                let name = identifier(&rest[offset..]);
                if !name.is_empty() {
                    out.push((line_of[start + offset], name));
                }
                member_start = false;
            }
        }
    }
    out
}

fn sources(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn modules_use_only_the_layers_below_them() {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/src"));
    let mut files = Vec::new();
    sources(root, &mut files);
    let rank = |name: &str| LAYERS.iter().position(|l| *l == name);
    let mut wrong = Vec::new();
    for file in &files {
        let relative = file.strip_prefix(root).unwrap();
        let module = module_of(relative);
        if module == "lib" || file.file_name().is_some_and(|n| n == "tests.rs") {
            continue;
        }
        let own = rank(&module).unwrap_or_else(|| panic!("{module} is not in LAYERS"));
        for (line, used) in references(&std::fs::read_to_string(file).unwrap()) {
            // Items of the crate root (`one_of`, `Error`) sit under every module.
            let Some(theirs) = rank(&used) else { continue };
            if used == "testing" && module != "testing" {
                wrong.push(format!(
                    "{}:{line}: {module} uses the tests' helpers",
                    relative.display()
                ));
            } else if theirs > own {
                wrong.push(format!(
                    "{}:{line}: {module} uses {used}",
                    relative.display()
                ));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "imports that point up:\n{}",
        wrong.join("\n")
    );
    let declared: Vec<String> = std::fs::read_to_string(root.join("lib.rs"))
        .unwrap()
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';').to_string())
        .collect();
    for module in &declared {
        assert!(rank(module).is_some(), "{module} is not in LAYERS");
    }
}

#[test]
fn the_reader_sees_groups_over_several_lines() {
    let text = "use crate::{\n    job::{X, Y},\n    backend,\n};\nuse crate::trace::{a, b};\n";
    let found: Vec<(usize, String)> = references(text);
    assert_eq!(
        found,
        [
            (2, "job".to_string()),
            (3, "backend".to_string()),
            (5, "trace".to_string())
        ]
    );
}

#[test]
fn the_reader_sees_through_comments_and_tests() {
    let text = "use crate::job::X; // crate::backend\n/// [`crate::render`]\n#[cfg(test)]\nuse crate::testing;\n";
    let found: Vec<String> = references(text).into_iter().map(|(_, n)| n).collect();
    assert_eq!(found, ["job"]);
}
