//! Every `metaray render` example of README.md and docs/python.md, run as written in an empty
//! folder that sees the repository's `examples/` and `tests/data/` (the files the examples
//! use), at 64×48 so that the suite stays short. Commands that install, benchmark, open a
//! window or run on a cluster (a Slurm script) are not run.

mod common;

use common::stderr;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The `metaray render` commands of the shell blocks of a Markdown file (continuation lines
/// joined, comments dropped).
fn render_commands(markdown: &str) -> Vec<String> {
    let mut commands = Vec::new();
    let mut in_shell = false;
    let mut block = Vec::new();
    for line in markdown.lines() {
        if let Some(fence) = line.strip_prefix("```") {
            if in_shell {
                if !block.iter().any(|l: &String| l.contains("#SBATCH")) {
                    commands.extend(block.drain(..).filter(|l| l.starts_with("metaray render")));
                }
                block.clear();
                in_shell = false;
            } else {
                in_shell = fence == "sh";
            }
            continue;
        }
        if !in_shell {
            continue;
        }
        let code = match line.find("  #") {
            Some(at) => &line[..at],
            None => line,
        };
        match block.last_mut() {
            Some(last) if last.ends_with('\\') => {
                last.pop();
                last.push(' ');
                last.push_str(code.trim());
            }
            _ => block.push(code.trim().to_string()),
        }
    }
    commands
}

#[test]
fn the_documented_render_commands_run_in_an_empty_folder() {
    let mut commands = Vec::new();
    for doc in ["README.md", "docs/python.md"] {
        let text = std::fs::read_to_string(root().join(doc)).unwrap();
        commands.extend(render_commands(&text).into_iter().map(|c| (doc, c)));
    }
    assert!(commands.len() >= 10, "{commands:?}");
    let binary = Path::new(env!("CARGO_BIN_EXE_metaray"));
    for (doc, command) in commands {
        let dir = tempfile::tempdir().unwrap();
        std::os::unix::fs::symlink(
            root().join("examples").canonicalize().unwrap(),
            dir.path().join("examples"),
        )
        .unwrap();
        std::fs::create_dir(dir.path().join("tests")).unwrap();
        std::os::unix::fs::symlink(
            root().join("tests/data").canonicalize().unwrap(),
            dir.path().join("tests/data"),
        )
        .unwrap();
        let script = format!("{command} --width 64 --height 48 -q");
        let output = std::process::Command::new("bash")
            .args(["-c", &script])
            .env(
                "PATH",
                format!(
                    "{}:{}",
                    binary.parent().unwrap().display(),
                    std::env::var("PATH").unwrap()
                ),
            )
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "{doc}: `{command}` failed: {}",
            stderr(&output)
        );
        // It wrote what its -o names (the first frame of a pattern).
        let out = command
            .split_whitespace()
            .skip_while(|w| *w != "-o")
            .nth(1)
            .map(|o| o.trim_matches('\'').to_string());
        if let Some(out) = out {
            let first = std::fs::read_dir(
                dir.path()
                    .join(Path::new(&out).parent().unwrap_or(Path::new(""))),
            )
            .unwrap()
            .filter_map(|e| e.ok())
            .any(|e| !e.file_name().to_string_lossy().starts_with('.'));
            assert!(first, "{doc}: `{command}` wrote nothing for -o {out}");
        }
    }
}
