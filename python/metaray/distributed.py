"""Frame sequences on a Dask cluster: one task per frame (or chunk of frames).

Each worker reads its own input files and writes its frames atomically (a temporary name, then a
rename), so a worker killed mid-frame leaves no half-written frame: Dask runs the lost task again
elsewhere, and that write removes the dead worker's temporary file. Frames rendered apart match the CLI's frames of the same sequence: every task takes the
template (camera framing, lights, ground) from the sequence's first frame, as the CLI does.
"""

from __future__ import annotations

import os
from typing import Any, Dict, List, Optional, Sequence

from . import _metaray


class FramesFailed(RuntimeError):
    """Raised after the other frames are done, naming the frames that failed and why."""

    def __init__(self, failures: Dict[int, str]):
        self.failures = dict(sorted(failures.items()))
        lines = ", ".join(f"{n} ({why})" for n, why in self.failures.items())
        super().__init__(f"{len(self.failures)} frames failed: {lines}")




def _render_chunk(
    source: str,
    numbers: Sequence[int],
    output_pattern: str,
    keywords: Dict[str, Any],
    backend: str,
    threads: Optional[int],
    skip_existing: bool,
) -> List[int]:
    return _metaray.render_to_files(
        source, list(numbers), output_pattern, keywords, backend, threads, skip_existing
    )


def render_sequence(
    particles_pattern: "os.PathLike[str] | str",
    output_pattern: str,
    *,
    frames: Optional[str] = None,
    client: Any = None,
    skip_existing: bool = True,
    on_error: str = "stop",
    chunk_size: int = 1,
    progress: bool = False,
    backend: str = "cpu",
    threads: Optional[int] = None,
    **render_kwargs: Any,
) -> List[str]:
    """Renders a particle sequence (``out/fluid_{}.vtk``) or a scene file's frames on Dask.

    ``output_pattern`` numbers the frames as the CLI's ``-o`` does (``frames/f_{:04}.png``).
    ``frames`` (``"A..B[:STEP]"``) picks file numbers; ``client`` is a
    ``dask.distributed.Client`` (None: a local cluster for this call); ``skip_existing`` leaves
    frames on disk alone; ``on_error="stop"`` cancels the frames not yet started after the first
    failure, ``"skip"`` renders all others. ``render_kwargs`` are the keywords of
    :func:`metaray.render`. Returns the written paths in frame order; raises
    :class:`FramesFailed` with the frames that failed once the others are done.
    """
    from dask.distributed import Client, LocalCluster, as_completed

    if on_error not in ("stop", "skip"):
        raise ValueError(f"on_error = {on_error}: unknown policy (expected stop or skip)")
    if chunk_size < 1:
        raise ValueError(f"chunk_size = {chunk_size}: must be at least 1")
    source = os.fspath(particles_pattern)
    keywords = dict(render_kwargs)
    if frames is not None:
        keywords["frames"] = frames
    # The pattern as the CLI's -o reads it ({} or {:0N}), checked before any work.
    if not isinstance(output_pattern, str):
        raise ValueError(f"output_pattern = {output_pattern!r}: must be a string")
    _metaray.output_paths(output_pattern, [])
    numbers = _metaray.job_frames(source, keywords)
    paths = dict(zip(numbers, _metaray.output_paths(output_pattern, numbers)))
    if len(set(paths.values())) != len(paths):
        raise ValueError(f"output_pattern = {output_pattern}: needs {{}} or {{:04}} for the frame number")
    for folder in sorted({os.path.dirname(p) for p in paths.values()}):
        if folder:
            os.makedirs(folder, exist_ok=True)
    todo = [n for n in numbers if not (skip_existing and _metaray.is_complete_frame(paths[n]))]
    chunks = [todo[i : i + chunk_size] for i in range(0, len(todo), chunk_size)]

    own = client is None
    if own:
        cluster = LocalCluster(processes=True, threads_per_worker=1)
        client = Client(cluster)
    failures: Dict[int, str] = {}
    try:
        futures = {
            client.submit(
                _render_chunk,
                source,
                chunk,
                output_pattern,
                keywords,
                backend,
                threads,
                skip_existing,
                key=f"metaray-frames-{chunk[0]}-{chunk[-1]}-{os.getpid()}-{id(chunks)}",
                pure=False,
            ): chunk
            for chunk in chunks
        }
        bar = None
        if progress:
            try:
                from tqdm import tqdm

                bar = tqdm(total=len(todo), unit="frame")
            except ImportError:
                from dask.distributed import progress as dask_progress

                dask_progress(list(futures))
        for future in as_completed(list(futures)):
            chunk = futures[future]
            if future.status == "error":
                why = repr(future.exception())
                for n in chunk:
                    failures[n] = why
                if on_error == "stop":
                    for other in futures:
                        if not other.done():
                            other.cancel()
            elif future.status == "cancelled":
                for n in chunk:
                    failures.setdefault(n, "cancelled after an earlier failure")
            if bar is not None:
                bar.update(len(chunk))
        if bar is not None:
            bar.close()
    finally:
        if own:
            client.close()
            cluster.close()
    if failures:
        raise FramesFailed(failures)
    missing = [n for n in numbers if not _metaray.is_complete_frame(paths[n])]
    if missing:
        raise FramesFailed({n: "no output after its task finished" for n in missing})
    return [paths[n] for n in numbers]
