//! Sets `METARAY_VERSION` for `metaray --version`: the crate's version, followed by the git
//! commit when this is built from a checkout of the metaray repository (not from a published
//! crate, which has no repository around it).

use std::path::Path;
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let output = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .ok()?;
    output
        .status
        .success()
        .then(|| String::from_utf8_lossy(&output.stdout).trim().to_string())
}

fn main() {
    let version = std::env::var("CARGO_PKG_VERSION").expect("cargo sets CARGO_PKG_VERSION");
    let crate_dir = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let crate_dir = Path::new(&crate_dir);
    // Only metaray's own repository counts: a crate unpacked under some other repository
    // (a home directory kept in git) must not print that repository's commit.
    let ours = git(crate_dir, &["rev-parse", "--show-toplevel"]).filter(|top| {
        Path::new(top)
            .join("crates/metaray-cli/Cargo.toml")
            .is_file()
    });
    let commit = ours
        .as_ref()
        .and_then(|_| git(crate_dir, &["rev-parse", "--short=12", "HEAD"]));
    match commit {
        Some(commit) => println!("cargo:rustc-env=METARAY_VERSION={version} (git {commit})"),
        None => println!("cargo:rustc-env=METARAY_VERSION={version}"),
    }
    // Run again when HEAD moves: a checkout, or a commit on the current branch.
    println!("cargo:rerun-if-changed=build.rs");
    if let Some(git_dir) = ours.and_then(|_| git(crate_dir, &["rev-parse", "--absolute-git-dir"])) {
        let git_dir = Path::new(&git_dir);
        println!("cargo:rerun-if-changed={}", git_dir.join("HEAD").display());
        // Only files that exist: a missing one would make every build run this again.
        let packed = git_dir.join("packed-refs");
        if packed.is_file() {
            println!("cargo:rerun-if-changed={}", packed.display());
        }
        // The branch's ref may be packed now and written loose by the next commit: watch the
        // folder it will be written in (cargo scans a folder for any change), not just the file.
        if let Some(branch) = git(crate_dir, &["symbolic-ref", "-q", "HEAD"]) {
            let branch = git_dir.join(branch);
            if let Some(folder) = branch.parent().filter(|folder| folder.is_dir()) {
                println!("cargo:rerun-if-changed={}", folder.display());
            }
        }
    }
}
