//! Choosing a backend end to end: `auto` without a hardware GPU, and the BVH built on the
//! device.

mod common;

use common::{mean_difference, metaray, no_gpu_adapter, stderr};

/// `auto` takes a hardware GPU or the CPU, never a software adapter such as llvmpipe (which CI
/// has): the run names what rendered, and the picture is the one that backend makes when asked
/// for by name (byte for byte on the CPU).
#[test]
fn backend_auto_renders_on_the_cpu_without_a_hardware_gpu() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let size = ["render", "--width", "32", "--height", "24"];
    let auto = metaray(&[&size[..], &["-o", "auto.png"]].concat(), d);
    let err = stderr(&auto);
    assert!(auto.status.success(), "{err}");
    let line = err
        .lines()
        .find(|l| l.starts_with("backend: "))
        .unwrap_or_else(|| panic!("no backend line in {err}"));
    let cpu = metaray(
        &[&size[..], &["--backend", "cpu", "-q", "-o", "cpu.png"]].concat(),
        d,
    );
    assert!(cpu.status.success(), "{}", stderr(&cpu));
    let (auto_png, cpu_png) = (d.join("auto.png"), d.join("cpu.png"));
    if line.starts_with("backend: gpu") {
        assert!(
            !line.contains(", Cpu)"),
            "auto chose a software adapter: {line}"
        );
        let difference = mean_difference(&auto_png, &cpu_png);
        assert!(difference <= 1.0, "{line}: mean difference {difference}");
    } else {
        assert!(line.starts_with("backend: cpu"), "{line}");
        assert!(
            err.contains("no hardware GPU adapter") || err.contains("no GPU adapter found"),
            "auto says why it is the CPU: {err}"
        );
        assert_eq!(
            std::fs::read(&auto_png).unwrap(),
            std::fs::read(&cpu_png).unwrap(),
            "auto on the CPU is --backend cpu"
        );
    }
}

/// `--build gpu` builds each frame's BVH on the GPU backend's device (llvmpipe here): the same
/// picture as the CPU's tree, `build=gpu` in the summary; with the CPU backend it is bad input.
#[test]
fn the_bvh_built_on_the_device_draws_the_same_picture() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = [
        "render",
        "--backend",
        "gpu",
        "--demo",
        "paper-1k",
        "--width",
        "64",
        "--height",
        "48",
    ];
    let mut summaries = Vec::new();
    for build in ["cpu", "gpu"] {
        let output = metaray(
            &[
                &base[..],
                &["--build", build, "-q", "-o", &format!("{build}.png")],
            ]
            .concat(),
            d,
        );
        if !output.status.success() && no_gpu_adapter(&stderr(&output)) {
            eprintln!("skipped: {}", stderr(&output));
            return;
        }
        assert!(output.status.success(), "{}", stderr(&output));
        summaries.push(stderr(&output));
    }
    assert!(summaries[0].contains(" build=cpu "), "{}", summaries[0]);
    assert!(summaries[1].contains(" build=gpu "), "{}", summaries[1]);
    let difference = mean_difference(&d.join("cpu.png"), &d.join("gpu.png"));
    assert!(difference <= 1.0, "mean difference {difference}");
    let refused = metaray(
        &[
            "render",
            "--backend",
            "cpu",
            "--build",
            "gpu",
            "-o",
            "x.png",
        ],
        d,
    );
    assert_eq!(refused.status.code(), Some(2));
    let text = stderr(&refused);
    assert_eq!(text.lines().count(), 1, "{text}");
    assert!(
        text.contains("--build gpu: builds on the GPU backend's device"),
        "{text}"
    );
    assert!(!d.join("x.png").exists());
}
