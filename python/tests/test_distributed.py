"""Sequences on a Dask cluster of worker processes, against the CLI's frames of the same sequence."""

import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

# Dask is part of the test environment (scripts/test.sh installs it): no silent skip.
from dask.distributed import Client, LocalCluster

from metaray.distributed import FramesFailed, render_sequence

FRAMES = 6
FLAGS = dict(width=96, height=72, spp=2)


def write_sequence(folder: Path):
    folder.mkdir()
    rng = np.random.default_rng(1)
    base = rng.uniform(-1.5, 1.5, size=(60, 3))
    for n in range(FRAMES):
        moved = base + 0.1 * n * np.array([1.0, 0.5, 0.0])
        # Later frames grow, so that a per-frame framing (not the CLI's) would show.
        radii = 0.8 + 0.05 * n
        lines = ["x,y,z,radius"] + [f"{p[0]:.6f},{p[1]:.6f},{p[2]:.6f},{radii:.3f}" for p in moved]
        (folder / f"f_{n}.csv").write_text("\n".join(lines) + "\n")


def cli_frames(tmp_path: Path, flags=FLAGS) -> Path:
    exe = shutil.which("metaray", path=os.path.dirname(sys.executable))
    sizes = [f"--{k.replace('_', '-')}={v}" for k, v in flags.items()]
    out = subprocess.run(
        [exe, "render", "--particles", "seq/f_{}.csv", "--backend", "cpu", "-q", *sizes,
         "-o", "cli/f_{:02}.png"],
        cwd=tmp_path, capture_output=True, text=True,
    )
    assert out.returncode == 0, out.stderr
    return tmp_path / "cli"


def pixels(path):
    return np.asarray(Image.open(path))


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        with Client(c) as client:
            yield client


def test_a_sequence_on_dask_equals_the_clis_frames(tmp_path, cluster):
    write_sequence(tmp_path / "seq")
    reference = cli_frames(tmp_path)
    (tmp_path / "dask").mkdir()
    paths = render_sequence(tmp_path / "seq" / "f_{}.csv", str(tmp_path / "dask" / "f_{:02}.png"),
                            client=cluster, **FLAGS)
    assert paths == [str(tmp_path / "dask" / f"f_{n:02}.png") for n in range(FRAMES)]
    for n in range(FRAMES):
        np.testing.assert_array_equal(pixels(paths[n]), pixels(reference / f"f_{n:02}.png"), err_msg=f"frame {n}")


def test_a_killed_worker_loses_no_frame(tmp_path, cluster):
    write_sequence(tmp_path / "seq")
    # Frames of a few tenths of a second, so that the kill lands while frames are traced.
    heavy = dict(width=320, height=240, spp=4, max_depth=4)
    reference = cli_frames(tmp_path, heavy)
    out = tmp_path / "dask"
    out.mkdir()
    pids = list(cluster.run(os.getpid).values())
    result = {}

    def run():
        try:
            result["paths"] = render_sequence(tmp_path / "seq" / "f_{}.csv", str(out / "f_{:02}.png"),
                                              client=cluster, threads=1, **heavy)
        except BaseException as e:  # noqa: BLE001 - reported below
            result["error"] = e

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 60
    while not any(out.glob("f_*.png")) and time.monotonic() < deadline:
        time.sleep(0.01)
    done_at_kill = len(list(out.glob("f_*.png")))
    os.kill(pids[0], 9)
    thread.join(timeout=180)
    assert not thread.is_alive(), "the sequence did not finish after a worker was killed"
    assert "error" not in result, result.get("error")
    assert done_at_kill < FRAMES - 1, f"{done_at_kill} frames were done before the kill"
    for n in range(FRAMES):
        np.testing.assert_array_equal(pixels(out / f"f_{n:02}.png"), pixels(reference / f"f_{n:02}.png"))
    assert sorted(p.name for p in out.iterdir()) == [f"f_{n:02}.png" for n in range(FRAMES)]


def test_skip_existing_leaves_frames_alone_and_failures_are_listed(tmp_path, cluster):
    write_sequence(tmp_path / "seq")
    out = tmp_path / "dask"
    out.mkdir()
    render_sequence(tmp_path / "seq" / "f_{}.csv", str(out / "f_{}.png"), client=cluster, frames="0..3", **FLAGS)
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    time.sleep(0.05)
    paths = render_sequence(tmp_path / "seq" / "f_{}.csv", str(out / "f_{}.png"), client=cluster, **FLAGS)
    assert len(paths) == FRAMES
    for name, mtime in before.items():
        assert (out / name).stat().st_mtime_ns == mtime, f"{name} was rewritten"
    (tmp_path / "seq" / "f_4.csv").write_text("x,y,z,radius\n0,nan,0,1\n")
    with pytest.raises(FramesFailed) as failed:
        render_sequence(tmp_path / "seq" / "f_{}.csv", str(tmp_path / "again_{}.png"), client=cluster,
                        on_error="skip", **FLAGS)
    assert list(failed.value.failures) == [4]
    assert "f_4.csv" in str(failed.value)
    written = sorted(p.name for p in tmp_path.glob("again_*.png"))
    assert written == [f"again_{n}.png" for n in range(FRAMES) if n != 4]


@pytest.mark.parametrize("pattern", ["f_{n}.png", "f_{.png", "f_{}_{}.png", "f_{:x}.png"])
def test_a_bad_output_pattern_is_a_value_error_before_any_work(tmp_path, pattern):
    """A pattern the CLI's -o refuses is refused here, naming the keyword, before any folder is
    made or any worker starts (they gave KeyError, IndexError, a bare message, or failed on
    every worker)."""
    write_sequence(tmp_path / "seq")
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="output_pattern"):
        render_sequence(tmp_path / "seq" / "f_{}.csv", str(out / pattern), **FLAGS)
    assert not out.exists()
