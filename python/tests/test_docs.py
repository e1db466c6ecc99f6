"""The Python snippets of README.md and docs/python.md, run as written in an empty folder that
sees the repository's examples/ and tests/data/ (the files they use). Snippets that need a
remote cluster or Slurm are not run; a local Dask cluster is."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def snippets():
    found = []
    for doc in ["README.md", "docs/python.md"]:
        text = (ROOT / doc).read_text()
        for k, code in enumerate(re.findall(r"```python\n(.*?)```", text, re.S)):
            if "tcp://" in code or "SLURMCluster" in code:
                continue
            found.append(pytest.param(code, id=f"{doc}-{k}"))
    return found


@pytest.mark.parametrize("code", snippets())
def test_documented_snippet_runs_in_an_empty_folder(code, tmp_path):
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(ROOT / "tests" / "data")
    # The Dask example's guard: a local cluster starts worker processes, which re-import the
    # main module.
    script = "if __name__ == '__main__':\n" + "".join(f"    {line}\n" for line in code.splitlines())
    (tmp_path / "snippet.py").write_text(script)
    result = subprocess.run(
        [sys.executable, "snippet.py"], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr[-3000:]
    if "render_sequence" in code:
        # The README's sequence writes its frames into a folder that did not exist.
        assert sorted(os.listdir(tmp_path / "frames")) == ["f_0005.png"]


def test_render_sequence_makes_missing_folders_absolute_or_relative(tmp_path):
    from metaray.distributed import render_sequence

    (tmp_path / "seq").mkdir()
    for n in range(2):
        (tmp_path / "seq" / f"f_{n}.csv").write_text(f"x,y,z,radius\n{n * 0.1},0,0,0.5\n")
    out = tmp_path / "deep" / "frames" / "f_{:04}.png"
    paths = render_sequence(
        str(tmp_path / "seq" / "f_{}.csv"), str(out), width=16, height=12, on_error="skip"
    )
    assert [os.path.basename(p) for p in paths] == ["f_0000.png", "f_0001.png"]
    # An empty frame (a full disk, a killed copy) is not kept as done.
    Path(paths[1]).write_bytes(b"")
    again = render_sequence(str(tmp_path / "seq" / "f_{}.csv"), str(out), width=16, height=12)
    assert again == paths and os.path.getsize(paths[1]) > 0
