"""metaray: ray traces large, changing sets of metaballs directly (Gourmel et al. 2009).

numpy in, numpy out. Every keyword of :func:`render` means what the ``metaray render`` flag of the
same name means (``camera_pos`` is ``--camera-pos``), with the same defaults, because both go
through the library's one render job.

>>> import numpy as np, metaray
>>> image = metaray.render(np.zeros((1, 3)), 1.0, width=64, height=48)
>>> image.shape, image.dtype
((48, 64, 4), dtype('float32'))
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Dict, Optional

import numpy as np



def _find_oidn() -> None:
    """Points ``OIDN_DIR`` at the ``pyoidn`` wheel's Open Image Denoise libraries (the ``denoise``
    extra) unless it is set: the native code opens OIDN from there when a frame is denoised."""
    if "OIDN_DIR" in os.environ:
        return
    import importlib.util

    # (Found without importing pyoidn, which would load its own bindings.)
    spec = importlib.util.find_spec("pyoidn")
    if spec is None or spec.origin is None:
        return
    folder = os.path.join(os.path.dirname(spec.origin), "oidn")
    if os.path.isdir(folder):
        os.environ["OIDN_DIR"] = folder


_find_oidn()

from . import _metaray  # noqa: E402 (after OIDN_DIR is set)

__version__ = _metaray.__version__

__all__ = [
    "Particles",
    "read_particles",
    "render",
    "render_file",
    "to_srgb8",
    "write_image",
]


@dataclass
class Particles:
    """Particles read from a file: centers, support radii, colors (or None) and every attribute."""

    positions: np.ndarray
    """(N, 3) float32 centers."""
    radii: np.ndarray
    """(N,) float32 support radii (the file's radius attribute, or ``radius``, times the scale)."""
    colors: Optional[np.ndarray] = None
    """(N, 3) float32 linear RGB when the file has colors, else None."""
    attributes: Dict[str, np.ndarray] = field(default_factory=dict)
    """Every per-particle value of the file by name: (N,) or (N, k) float32."""

    def __len__(self) -> int:
        return len(self.positions)


def read_particles(
    path: "os.PathLike[str] | str",
    *,
    format: Optional[str] = None,
    radius: Optional[float] = None,
    radius_attr: Optional[str] = None,
    radius_scale: Optional[float] = None,
) -> Particles:
    positions, radii, colors, attributes = _metaray.read_particles(
        os.fspath(path), format, radius, radius_attr, radius_scale
    )
    return Particles(positions, radii, colors, dict(attributes))


# The docstring lists the formats the library registers, so that it never falls behind them.
read_particles.__doc__ = (
    "Reads a particle file in any format the CLI reads, chosen by its extension or `format`:\n\n"
    + "\n".join(
        f"- ``{name}`` ({', '.join('.' + e for e in extensions)}): {description}"
        for name, extensions, description in _metaray.particle_formats()
    )
    + "\n\nRaises FileNotFoundError for a missing file and ValueError (naming the file and line)"
    " for a malformed one."
)


def _floats(name: str, value: Any, ndim: int) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not an array of numbers ({e})") from None
    if array.ndim != ndim:
        raise ValueError(f"{name}: expected {ndim} dimensions, got shape {array.shape}")
    return np.ascontiguousarray(array)


def render(
    positions: "np.ndarray | Particles",
    radii: "np.ndarray | float | None" = None,
    *,
    strength: Optional[np.ndarray] = None,
    colors: Optional[np.ndarray] = None,
    scales: Optional[np.ndarray] = None,
    rotations: Optional[np.ndarray] = None,
    velocities: Optional[np.ndarray] = None,
    backend: str = "auto",
    threads: Optional[int] = None,
    **keywords: Any,
) -> np.ndarray:
    """Renders one frame of metaballs and returns it as a numpy array.

    ``positions`` (N, 3) and ``radii`` (N,) or a scalar (support radii), float32 or float64, any
    strides; or a :class:`Particles` as the only argument. The keywords are the settings
    table's (``metaray.settings()`` lists each with its doc and default; the ``.pyi`` stub gives
    their types): every flag of ``metaray render`` that has a keyword, ``_`` for ``-``, such as
    ``kernel``, ``threshold``, ``width``, ``particle_radius``, ``camera_pos`` or ``lights`` (a
    list of positions). ``ground`` takes ``"auto"`` (under the balls), None or False (none), or
    a height.

    ``scales`` (N, 3) and ``rotations`` (N, 4) make the balls ellipsoids: the semi-axes in radii
    along each ball's own x, y and z, and unit quaternions w, x, y, z (normalised) turning the
    ball's frame into the world, as a particle file's ``sx, sy, sz`` and ``qw, qx, qy, qz``.

    ``velocities`` (N, 3), in units per second, move the balls for motion blur under
    ``shutter=`` (the fraction of ``frame_interval``, by default 1/fps, the shutter stays open),
    as a particle file's ``velocity`` attribute does.

    Returns (H, W, 4) float32 linear RGBA; with ``aov="depth"`` (H, W) float32 (+inf on a miss),
    ``"mask"`` (H, W) bool, ``"normal"`` (H, W, 3) float32, ``"ao"`` (H, W) float32 in [0, 1],
    ``"albedo"`` (H, W, 3) float32 linear RGB. The GIL is released while rendering;
    Ctrl-C stops it within a second (KeyboardInterrupt). Bad input raises ValueError with the
    CLI's message.
    """
    if isinstance(positions, Particles):
        if radii is not None:
            raise TypeError("render(particles): the radii come from the particles")
        particles = positions
        positions, radii = particles.positions, particles.radii
        if colors is None:
            colors = particles.colors
        if strength is None:
            # As the CLI: a `strength` attribute weights each ball (negative ones carve).
            strength = particles.attributes.get("strength")
        # As the CLI: `sx, sy, sz` and `qw, qx, qy, qz` columns make the balls ellipsoids.
        if scales is None:
            scales = _columns(particles, ("sx", "sy", "sz"))
        if rotations is None:
            rotations = _columns(particles, ("qw", "qx", "qy", "qz"))
        # As the CLI: under a shutter, the velocities are the attribute `velocity_attr` names,
        # else the first of velocity, v, vel that is a vector.
        velocity_attr = keywords.pop("velocity_attr", None)
        if velocities is None and keywords.get("shutter"):
            names = (velocity_attr,) if velocity_attr else ("velocity", "v", "vel")
            velocities = next(
                (
                    particles.attributes[name]
                    for name in names
                    if np.ndim(particles.attributes.get(name)) == 2
                ),
                None,
            )
    if radii is None:
        if keywords.get("particle_radius") is None:
            raise TypeError("render() needs radii (an array or one number) or particle_radius")
        # SPH units: every support is 2 × smoothing_length × particle_radius.
        radii = keywords["particle_radius"]
    points = _floats("positions", positions, 2)
    if np.ndim(radii) == 0:
        sizes = np.full(len(points), radii, dtype=np.float32)
    else:
        sizes = _floats("radii", radii, 1)
    strengths = None if strength is None else _floats("strength", strength, 1)
    rgb = None if colors is None else _floats("colors", colors, 2)
    axes = None if scales is None else _floats("scales", scales, 2)
    turns = None if rotations is None else _floats("rotations", rotations, 2)
    moving = None if velocities is None else _floats("velocities", velocities, 2)
    return _metaray.render_arrays(
        points, sizes, strengths, rgb, axes, turns, moving, keywords, backend, threads
    )


def _columns(particles: Particles, names: "tuple[str, ...]") -> Optional[np.ndarray]:
    """The attributes `names` side by side, None when the particles have none of them."""
    found = [particles.attributes.get(name) for name in names]
    if all(column is None for column in found):
        return None
    if any(column is None for column in found):
        raise ValueError(
            f"ellipsoids need all of {', '.join(names)} or none "
            f"(attributes: {', '.join(particles.attributes)})"
        )
    return np.stack([np.asarray(column, dtype=np.float32) for column in found], axis=1)


def settings() -> Dict[str, Dict[str, str]]:
    """The keywords of :func:`render` and :func:`render_file`, from the settings table that the
    CLI's flags and scene files share: ``{keyword: {"doc": ..., "default": ...}}``."""
    rows, _ = _metaray.settings_table()
    return {keyword: {"doc": doc, "default": default} for keyword, doc, default in rows}


def render_file(
    path: "os.PathLike[str] | str",
    *,
    backend: str = "auto",
    threads: Optional[int] = None,
    **overrides: Any,
) -> "np.ndarray | Dict[int, np.ndarray]":
    """Renders a scene file (``.toml``) or a particle file through the same job as the CLI;
    keywords override the file as the CLI's flags do (``particles``, ``frames``, ``fps``, every
    keyword of :func:`render`). One frame comes back as an array, several as a dict of frame
    number to array."""
    return _metaray.render_file(os.fspath(path), overrides, backend, threads)


def to_srgb8(image: np.ndarray) -> np.ndarray:
    """(H, W, 3|4) linear float to uint8 sRGB (alpha kept linear): the bytes of the CLI's PNG."""
    return _metaray.to_srgb8(np.ascontiguousarray(image, dtype=np.float32))


def write_image(
    path: "os.PathLike[str] | str",
    image: np.ndarray,
    *,
    aov: Optional[str] = None,
    depth: Optional[np.ndarray] = None,
    normal: Optional[np.ndarray] = None,
    ao: Optional[np.ndarray] = None,
    albedo: Optional[np.ndarray] = None,
) -> None:
    """Writes an image as the CLI does, to a temporary name and renamed: (H, W, 3|4) shaded to
    .png or .exr (with ``depth`` (H, W), ``normal`` (H, W, 3), ``ao`` (H, W) and ``albedo``
    (H, W, 3) layers when given; absent ones are +inf, 0, 1 and 0), (H, W) depth to .pfm, (H, W)
    ``aov="mask"`` or ``"ao"``, or (H, W, 3) ``aov="normal"`` or ``"albedo"`` to .png."""
    array = np.ascontiguousarray(image, dtype=np.float32)

    def layer(a: Optional[np.ndarray]) -> Optional[np.ndarray]:
        return None if a is None else np.ascontiguousarray(a, dtype=np.float32)

    _metaray.write_image(os.fspath(path), array, aov, layer(depth), layer(normal), layer(ao), layer(albedo))
