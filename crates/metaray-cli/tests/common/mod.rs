//! What the binary's integration tests share.

#![allow(dead_code, reason = "each test binary uses some of these helpers")]

use std::path::Path;
use std::process::{Command, Output};

/// Runs the `metaray` binary with `args` in `cwd`.
pub fn metaray(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_metaray"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run metaray")
}

/// What a run printed on stderr.
pub fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// Mean absolute difference of two images (PNGs) in 8-bit levels.
pub fn mean_difference(a: &Path, b: &Path) -> f64 {
    let a = image::open(a).unwrap().to_rgb8();
    let b = image::open(b).unwrap().to_rgb8();
    assert_eq!(a.dimensions(), b.dimensions());
    let total: u64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| x.abs_diff(*y) as u64)
        .sum();
    total as f64 / a.as_raw().len() as f64
}

/// Asserts exit code 2, exactly one line on stderr containing `needle`, and an empty folder
/// apart from `keep`.
pub fn assert_bad_input(args: &[&str], needle: &str, setup: impl FnOnce(&Path)) {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let before: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let output = metaray(args, dir.path());
    let err = stderr(&output);
    assert_eq!(output.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{args:?}: not one line: {err}"
    );
    assert!(
        err.contains(needle),
        "{args:?}: {err:?} does not mention {needle:?}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let after: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(before, after, "{args:?} left files behind");
}

pub fn write(dir: &Path, name: &str, text: &str) {
    std::fs::write(dir.join(name), text).unwrap();
}

/// Runs `base` then `extra` in `cwd`, asserting success; returns what it printed on stderr.
pub fn metaray_ok(base: &[&str], extra: &[&str], cwd: &Path) -> String {
    let args: Vec<&str> = base.iter().chain(extra).copied().collect();
    let output = metaray(&args, cwd);
    assert!(output.status.success(), "{args:?}: {}", stderr(&output));
    stderr(&output)
}

/// True when a `--backend gpu` run failed only because this machine has no GPU adapter at all
/// (not even llvmpipe): the one reason a GPU test may skip, and never under
/// `METARAY_REQUIRE_GPU`. Any other failure is a failure.
pub fn no_gpu_adapter(stderr: &str) -> bool {
    let missing = stderr.contains("no GPU adapter found");
    assert!(
        !(missing && std::env::var_os("METARAY_REQUIRE_GPU").is_some()),
        "METARAY_REQUIRE_GPU is set: {stderr}"
    );
    missing
}
