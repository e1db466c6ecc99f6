import os
from typing import Any, Dict, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str

class Particles:
    positions: npt.NDArray[np.float32]
    radii: npt.NDArray[np.float32]
    colors: Optional[npt.NDArray[np.float32]]
    attributes: Dict[str, npt.NDArray[np.float32]]
    def __init__(
        self,
        positions: npt.NDArray[np.float32],
        radii: npt.NDArray[np.float32],
        colors: Optional[npt.NDArray[np.float32]] = ...,
        attributes: Dict[str, npt.NDArray[np.float32]] = ...,
    ) -> None: ...
    def __len__(self) -> int: ...

def read_particles(
    path: Union[str, os.PathLike[str]],
    *,
    format: Optional[str] = ...,
    radius: Optional[float] = ...,
    radius_attr: Optional[str] = ...,
    radius_scale: Optional[float] = ...,
) -> Particles: ...
def render(
    positions: Union[npt.ArrayLike, Particles],
    radii: Union[npt.ArrayLike, float, None] = ...,
    *,
    strength: Optional[npt.ArrayLike] = ...,
    colors: Optional[npt.ArrayLike] = ...,
    scales: Optional[npt.ArrayLike] = ...,
    rotations: Optional[npt.ArrayLike] = ...,
    velocities: Optional[npt.ArrayLike] = ...,
    # settings: the lines below are the settings table's (`metaray settings pyi`)
    demo: Optional[str] = ...,
    time: Optional[float] = ...,
    particles: Union[str, os.PathLike[str], None] = ...,
    format: Optional[str] = ...,
    radius: Optional[float] = ...,
    radius_attr: Optional[str] = ...,
    radius_scale: Optional[float] = ...,
    particle_radius: Optional[float] = ...,
    smoothing_length: Optional[float] = ...,
    kernel: Optional[str] = ...,
    threshold: Optional[float] = ...,
    surface_threshold: Optional[float] = ...,
    sph_weights: Optional[str] = ...,
    anisotropic: Optional[bool] = ...,
    aniso_radius: Optional[float] = ...,
    aniso_max_ratio: Optional[float] = ...,
    aniso_min_neighbors: Optional[int] = ...,
    aniso_smoothing: Optional[float] = ...,
    camera_pos: Optional[Sequence[float]] = ...,
    look_at: Optional[Sequence[float]] = ...,
    up: Optional[Sequence[float]] = ...,
    fov: Optional[float] = ...,
    aperture: Optional[float] = ...,
    focus_distance: Optional[float] = ...,
    lights: Optional[Sequence[Sequence[float]]] = ...,
    sphere_lights: Optional[Sequence[Sequence[float]]] = ...,
    ground: Union[str, float, bool, None] = ...,
    color_by: Optional[str] = ...,
    colormap: Optional[str] = ...,
    range: Optional[Sequence[float]] = ...,
    mirror: Optional[float] = ...,
    transparency: Optional[float] = ...,
    ior: Optional[float] = ...,
    material: Optional[str] = ...,
    absorption: Optional[Sequence[float]] = ...,
    roughness: Optional[float] = ...,
    background: Optional[Sequence[float]] = ...,
    environment: Optional[str] = ...,
    width: Optional[int] = ...,
    height: Optional[int] = ...,
    spp: Optional[int] = ...,
    max_depth: Optional[int] = ...,
    min_ray_weight: Optional[float] = ...,
    integrator: Optional[str] = ...,
    clamp: Optional[float] = ...,
    seed: Optional[int] = ...,
    denoise: Optional[bool] = ...,
    shutter: Optional[float] = ...,
    shutter_position: Optional[str] = ...,
    frame_interval: Optional[float] = ...,
    velocity_attr: Optional[str] = ...,
    aov: Optional[str] = ...,
    ao_distance: Optional[float] = ...,
    frames: Optional[str] = ...,
    fps: Optional[float] = ...,
    on_error: Optional[str] = ...,
    leaf_size: Optional[int] = ...,
    memory_budget: Optional[int] = ...,
    # end of settings
    backend: str = ...,
    threads: Optional[int] = ...,
) -> np.ndarray: ...
def settings() -> Dict[str, Dict[str, str]]: ...
def render_file(
    path: Union[str, os.PathLike[str]],
    *,
    backend: str = ...,
    threads: Optional[int] = ...,
    **overrides: Any,
) -> Union[np.ndarray, Dict[int, np.ndarray]]: ...
def to_srgb8(image: npt.ArrayLike) -> npt.NDArray[np.uint8]: ...
def write_image(
    path: Union[str, os.PathLike[str]],
    image: npt.ArrayLike,
    *,
    aov: Optional[str] = ...,
    depth: Optional[npt.ArrayLike] = ...,
    normal: Optional[npt.ArrayLike] = ...,
    ao: Optional[npt.ArrayLike] = ...,
    albedo: Optional[npt.ArrayLike] = ...,
) -> None: ...
