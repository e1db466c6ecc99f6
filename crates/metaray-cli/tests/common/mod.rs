//! What the binary's integration tests share.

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
