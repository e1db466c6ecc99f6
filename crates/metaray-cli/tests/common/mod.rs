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
