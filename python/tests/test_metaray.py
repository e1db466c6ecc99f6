"""The Python package against the CLI it shares the render job with."""

import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import metaray

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
FIXTURES = ["droplets.csv", "cloud.ply", "column.vtk", "splash.bgeo.gz", "water.pdb", "melt.lammpstrj", "water.xyz"]


def cli(*args, cwd):
    """The console script the package installs (the same command line as the native binary)."""
    exe = shutil.which("metaray", path=os.path.dirname(sys.executable))
    assert exe, "the metaray console script is not installed next to python"
    out = subprocess.run([exe, *map(str, args)], cwd=cwd, capture_output=True, text=True)
    return out


def png(path):
    return np.asarray(Image.open(path))


def read_pfm(path):
    data = Path(path).read_bytes()
    header, rest = data.split(b"\n", 3)[:3], data.split(b"\n", 3)[3]
    width, height = map(int, header[1].split())
    scale = float(header[2])
    values = np.frombuffer(rest, dtype="<f4" if scale < 0 else ">f4", count=width * height)
    return values.reshape(height, width)[::-1]


def seeded_scene(seed=7, n=40):
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-1.5, 1.5, size=(n, 3))
    radii = rng.uniform(0.6, 1.2, size=n)
    return positions, radii


def write_csv(path, positions, radii):
    with open(path, "w") as f:
        f.write("x,y,z,radius\n")
        for p, r in zip(positions, radii):
            f.write(f"{p[0]:.9g},{p[1]:.9g},{p[2]:.9g},{r:.9g}\n")


SIZE = dict(width=64, height=48)


def test_render_equals_the_clis_png_for_the_same_flags(tmp_path):
    positions, radii = seeded_scene()
    write_csv(tmp_path / "scene.csv", positions, radii)
    for flags, keywords in [
        ([], {}),
        (["--mirror", "0.6", "--kernel", "wyvill", "--threshold", "0.4"], dict(mirror=0.6, kernel="wyvill", threshold=0.4)),
        (["--light", "5,9,4", "--no-ground", "--background", "0.2,0.1,0.3", "--spp", "2"],
         dict(lights=[(5, 9, 4)], ground=None, background=(0.2, 0.1, 0.3), spp=2)),
        (["--camera-pos", "0,2,9", "--look-at", "0,0,0", "--fov", "35", "--ground", "-2"],
         dict(camera_pos=(0, 2, 9), look_at=(0, 0, 0), fov=35, ground=-2.0)),
        (["--integrator", "path", "--seed", "9", "--spp", "2"], dict(integrator="path", seed=9, spp=2)),
        (["--integrator", "path", "--material", "glass", "--ior", "1.4", "--absorption", "0.3,0.1,0.05"],
         dict(integrator="path", material="glass", ior=1.4, absorption=(0.3, 0.1, 0.05))),
        # Denoised by OIDN, which the test environment has (scripts/test.sh sets OIDN_DIR).
        (["--integrator", "path", "--material", "glass", "--spp", "2", "--denoise"],
         dict(integrator="path", material="glass", spp=2, denoise=True)),
        (["--integrator", "path", "--material", "plastic", "--roughness", "0.3", "--environment", "0.4,0.5,0.6",
          "--sphere-light", "3,8,4,1.5,6,6,5", "--aperture", "0.05", "--focus-distance", "6", "--spp", "2"],
         dict(integrator="path", material="plastic", roughness=0.3, environment="0.4,0.5,0.6",
              sphere_lights=[(3, 8, 4, 1.5, 6, 6, 5)], aperture=0.05, focus_distance=6.0, spp=2)),
    ]:
        out = cli("render", "--particles", "scene.csv", "--backend", "cpu", "-q",
                  "--width", 64, "--height", 48, *flags, "-o", "cli.png", cwd=tmp_path)
        assert out.returncode == 0, out.stderr
        image = metaray.render(positions, radii, backend="cpu", **SIZE, **keywords)
        assert image.shape == (48, 64, 4) and image.dtype == np.float32
        ours = metaray.to_srgb8(image)[..., :3].astype(int)
        theirs = png(tmp_path / "cli.png").astype(int)
        assert np.abs(ours - theirs).max() <= 1, flags
        assert (ours == theirs).mean() > 0.99, flags


def test_the_ao_and_albedo_buffers_equal_the_clis_pngs(tmp_path):
    positions, radii = seeded_scene(4)
    write_csv(tmp_path / "scene.csv", positions, radii)
    common = ["render", "--particles", "scene.csv", "--backend", "cpu", "-q", "--width", 64, "--height", 48, "--spp", 4]
    assert cli(*common, "--aov", "ao", "--ao-distance", "1.5", "-o", "ao.png", cwd=tmp_path).returncode == 0
    assert cli(*common, "--aov", "albedo", "-o", "albedo.png", cwd=tmp_path).returncode == 0
    ao = metaray.render(positions, radii, aov="ao", ao_distance=1.5, spp=4, backend="cpu", **SIZE)
    assert ao.shape == (48, 64) and ao.dtype == np.float32
    assert (ao >= 0).all() and (ao <= 1).all() and (ao < 1).any()
    assert np.abs(np.round(ao * 255).astype(int) - png(tmp_path / "ao.png").astype(int)).max() <= 1
    albedo = metaray.render(positions, radii, aov="albedo", spp=4, backend="cpu", **SIZE)
    assert albedo.shape == (48, 64, 3)
    ours = metaray.to_srgb8(albedo).astype(int)
    assert np.abs(ours - png(tmp_path / "albedo.png").astype(int)).max() <= 1


def test_aovs_equal_the_clis_pfm_and_mask(tmp_path):
    positions, radii = seeded_scene(3)
    write_csv(tmp_path / "scene.csv", positions, radii)
    common = ["render", "--particles", "scene.csv", "--backend", "cpu", "-q", "--width", 64, "--height", 48]
    assert cli(*common, "--aov", "depth", "-o", "d.pfm", cwd=tmp_path).returncode == 0
    assert cli(*common, "--aov", "mask", "-o", "m.png", cwd=tmp_path).returncode == 0
    depth = metaray.render(positions, radii, aov="depth", backend="cpu", **SIZE)
    assert depth.shape == (48, 64) and depth.dtype == np.float32
    np.testing.assert_array_equal(depth, read_pfm(tmp_path / "d.pfm"))
    assert np.isinf(depth).any() and np.isfinite(depth).any()
    mask = metaray.render(positions, radii, aov="mask", backend="cpu", **SIZE)
    assert mask.dtype == np.bool_
    np.testing.assert_array_equal(mask, png(tmp_path / "m.png") == 255)
    normal = metaray.render(positions, radii, aov="normal", backend="cpu", **SIZE)
    assert normal.shape == (48, 64, 3)
    lengths = np.linalg.norm(normal[mask], axis=1)
    assert np.allclose(lengths, 1, atol=1e-4)


def test_float64_strided_and_scalar_inputs_render_the_same(tmp_path):
    positions, radii = seeded_scene(11)
    base = metaray.render(positions.astype(np.float32), radii.astype(np.float32), backend="cpu", **SIZE)
    wide = np.zeros((len(positions), 6))
    wide[:, ::2] = positions
    strided = wide[:, ::2]
    assert not strided.flags["C_CONTIGUOUS"]
    fortran = np.asfortranarray(positions)
    for p in (positions, strided, fortran):
        np.testing.assert_array_equal(metaray.render(p, radii, backend="cpu", **SIZE), base)
    one = metaray.render(positions, 0.9, backend="cpu", **SIZE)
    np.testing.assert_array_equal(one, metaray.render(positions, np.full(len(positions), 0.9), backend="cpu", **SIZE))


@pytest.mark.parametrize("name", FIXTURES)
def test_read_particles_matches_the_rust_readers(tmp_path, name):
    particles = metaray.read_particles(EXAMPLES / name, radius=0.5)
    n = len(particles)
    assert particles.positions.shape == (n, 3) and particles.positions.dtype == np.float32
    assert particles.radii.shape == (n,) and (particles.radii > 0).all()
    # The CLI reads the same file into the same balls: same count, and the same picture from
    # the particles read here.
    out = cli("render", "--particles", EXAMPLES / name, "--radius", "0.5", "--backend", "cpu",
              "--width", 48, "--height", 36, "-o", "cli.png", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert f"balls={n} " in out.stderr
    image = metaray.render(particles, backend="cpu", width=48, height=36)
    assert np.abs(metaray.to_srgb8(image)[..., :3].astype(int) - png(tmp_path / "cli.png").astype(int)).max() <= 1


def test_read_particles_documents_and_accepts_every_registered_format(tmp_path):
    """The docstring and `format=` come from the library's one registry of formats."""
    formats = metaray._metaray.particle_formats()
    assert {name for name, _, _ in formats} >= {"csv", "ply", "vtk", "bgeo", "pdb", "lammps", "xyz"}
    for name, extensions, _ in formats:
        assert f"``{name}``" in metaray.read_particles.__doc__, name
        for extension in extensions:
            assert f".{extension}" in metaray.read_particles.__doc__, extension
    # A CSV read under each other format's name is that format's error, not the CSV reader's
    # success: the name reaches the registry.
    csv = EXAMPLES / "droplets.csv"
    assert len(metaray.read_particles(csv, format="csv")) > 0
    for name, _, _ in formats:
        if name != "csv":
            with pytest.raises(ValueError):
                metaray.read_particles(csv, format=name, radius=0.5)
    with pytest.raises(ValueError, match=r"format = nope: unknown format \(expected .*csv"):
        metaray.read_particles(csv, format="nope")


def test_read_particles_values_match_the_csv_text():
    rows = [line.split(",") for line in (EXAMPLES / "droplets.csv").read_text().splitlines()
            if line.strip() and not line.startswith("#")]
    header = [h.strip() for h in rows[0]]
    values = np.array(rows[1:], dtype=np.float64)
    particles = metaray.read_particles(EXAMPLES / "droplets.csv")
    column = {name: values[:, i] for i, name in enumerate(header)}
    np.testing.assert_allclose(particles.positions, np.stack([column["x"], column["y"], column["z"]], 1), rtol=1e-6)
    np.testing.assert_allclose(particles.radii, column["radius"], rtol=1e-6)
    np.testing.assert_allclose(particles.colors, np.stack([column["r"], column["g"], column["b"]], 1), rtol=1e-6)
    np.testing.assert_allclose(particles.attributes["strength"], column["strength"], rtol=1e-6)


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: metaray.render(np.array([[0, np.nan, 0]]), 1.0), "not finite"),
        (lambda: metaray.render(np.zeros((1, 3)), -1.0), "radius -1"),
        (lambda: metaray.render(np.zeros((3, 2)), 1.0), "expected shape (N, 3)"),
        (lambda: metaray.render(np.zeros((3, 3)), np.ones(2)), "radii: 2 values for 3 positions"),
        (lambda: metaray.render(np.zeros((1, 3)), 1.0, kernel="gauss"), "kernel = gauss: unknown kernel"),
        (lambda: metaray.render(np.zeros((1, 3)), 1.0, mirror=2), "mirror = 2: must be between 0 and 1"),
        (lambda: metaray.render(np.zeros((1, 3)), 1.0, width=0), "width = 0"),
        (lambda: metaray.render(np.zeros((1, 3)), 1.0, backend="fpga"), "backend = fpga"),
        (lambda: metaray.render_file(EXAMPLES / "droplets.csv", threshold=-1), "threshold = -1"),
        (lambda: metaray.read_particles(EXAMPLES / "droplets.csv", format="gro"), "format = gro"),
        # Refused up front, before a thread is started or a pixel allocated.
        (lambda: metaray.render(np.zeros((3, 3)), 1.0, threads=10**6), "threads = 1000000: at most 1024"),
        (
            lambda: metaray.render(np.zeros((3, 3)), 1.0, width=32768, height=32768, memory_budget=10),
            "memory budget",
        ),
        (
            lambda: metaray.render(np.zeros((3, 3)), 1.0, particle_radius=0.01, smoothing_length=1e30),
            "smoothing_length = 1e30",
        ),
        (lambda: metaray.read_particles("/dev/zero", format="ply", radius=1.0), "not a PLY file"),
    ],
)
def test_bad_input_raises_value_error_naming_the_problem(call, needle):
    with pytest.raises(ValueError) as raised:
        call()
    assert needle in str(raised.value)


def test_files_bad_or_missing_raise_and_write_nothing(tmp_path):
    (tmp_path / "bad.csv").write_text("x,y,z,radius\n0,0,0,1\n1,nan,0,1\n")
    with pytest.raises(ValueError, match="bad.csv:3"):
        metaray.read_particles(tmp_path / "bad.csv")
    scene = tmp_path / "glass.toml"
    scene.write_text('[particles]\nfile = "bad.csv"\n[material]\nior = 9\n')
    with pytest.raises(ValueError, match=r"glass.toml: \[material\] ior = 9"):
        metaray.render_file(scene)
    with pytest.raises(FileNotFoundError):
        metaray.read_particles(tmp_path / "absent.csv")
    with pytest.raises(ValueError):
        metaray.write_image(tmp_path / "x.png", np.zeros((4, 4, 5)))
    with pytest.raises(TypeError, match="unknown keyword 'bogus'"):
        metaray.render(np.zeros((1, 3)), 1.0, bogus=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "glass.toml"]


def test_write_image_writes_what_the_cli_writes(tmp_path):
    out = cli("render", "--particles", EXAMPLES / "droplets.csv", "--backend", "cpu", "-q",
              "--width", 40, "--height", 30, "-o", "cli.png", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    image = metaray.render_file(EXAMPLES / "droplets.csv", backend="cpu", width=40, height=30)
    metaray.write_image(tmp_path / "py.png", image)
    np.testing.assert_array_equal(png(tmp_path / "py.png"), png(tmp_path / "cli.png"))
    frames = metaray.render_file(EXAMPLES / "orbit.toml", backend="cpu", width=40, height=30, frames="0..2")
    assert sorted(frames) == [0, 1] and frames[0].shape == (30, 40, 4)
    depth = metaray.render(np.zeros((1, 3)), 2.0, aov="depth", backend="cpu", width=16, height=12)
    metaray.write_image(tmp_path / "d.pfm", depth)
    np.testing.assert_array_equal(read_pfm(tmp_path / "d.pfm"), depth)
    # An EXR of the shaded image with its depth, normal, ao and albedo layers is the file the
    # CLI writes.
    out = cli("render", "--particles", EXAMPLES / "droplets.csv", "--backend", "cpu", "-q",
              "--width", 40, "--height", 30, "-o", "cli.exr", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    layers = {aov: metaray.render_file(EXAMPLES / "droplets.csv", backend="cpu", width=40, height=30,
                                       aov=aov) for aov in ["depth", "normal", "ao", "albedo"]}
    metaray.write_image(tmp_path / "e.exr", image, **layers)
    assert (tmp_path / "e.exr").read_bytes() == (tmp_path / "cli.exr").read_bytes()


def test_ctrl_c_stops_a_render_soon():
    positions, radii = seeded_scene(5, 400)
    kwargs = dict(backend="cpu", spp=16, max_depth=8)
    # A hundredth of the interrupted render's pixels, timed on this machine in this run: the
    # yardstick (a wall-clock limit alone fails on a slow or busy machine).
    start = time.monotonic()
    metaray.render(positions, radii, width=160, height=120, **kwargs)
    hundredth = time.monotonic() - start
    main = threading.get_ident()
    def interrupt():
        time.sleep(0.5)
        signal.pthread_kill(main, signal.SIGINT)
    # Python's own handler, whatever this process inherited: a shell that starts a job in the
    # background (`cmd &`) has it ignore SIGINT, and Python then never raises KeyboardInterrupt.
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        threading.Thread(target=interrupt, daemon=True).start()
        start = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            metaray.render(positions, radii, width=1600, height=1200, **kwargs)
        after_interrupt = time.monotonic() - start - 0.5
    finally:
        signal.signal(signal.SIGINT, inherited)
    # Uncancelled, the render would take about 100 yardsticks after the interrupt; cancelled, it
    # stops within a row of each thread.
    assert after_interrupt < 0.5 + 10 * hundredth, (
        f"stopped {after_interrupt:.2f} s after the interrupt; 1/100 of the render takes {hundredth:.2f} s")


def test_the_console_script_is_the_cli(tmp_path):
    out = cli("render", "--bogus", cwd=tmp_path)
    assert out.returncode == 2 and "--bogus" in out.stderr
    out = cli("--version", cwd=tmp_path)
    assert out.returncode == 0 and metaray.__version__ in out.stdout


def test_sph_units_as_splashsurf_gives_them():
    fluid = metaray.read_particles(ROOT / "tests" / "data" / "ParticleData_Fluid_50.bgeo", radius=1.0)
    # Equal weights: the same picture in plain units, support 2 × 2 × 0.025, cubic kernel, 0.6 of
    # the rest field. (By default each particle weighs by its volume, as splashsurf's level set.)
    sph = metaray.render(fluid.positions, particle_radius=0.025, sph_weights="equal",
                         backend="cpu", **SIZE)
    volume = metaray.render(fluid.positions, particle_radius=0.025, backend="cpu", **SIZE)
    assert np.abs(volume - sph).mean() > 0.005
    plain = metaray.render(fluid.positions, 0.1, kernel="cubic", backend="cpu",
                           threshold=0.6 * _rest_field_cubic(0.1, 0.05), **SIZE)
    assert np.abs(metaray.to_srgb8(sph).astype(int) - metaray.to_srgb8(plain).astype(int)).max() <= 1


def _rest_field_cubic(support, spacing):
    # The M4 cubic spline scaled to K(0) = 1, summed over a cubic lattice (independent of Rust).
    total = 0.0
    n = int(np.ceil(support / spacing))
    for i in range(-n, n + 1):
        for j in range(-n, n + 1):
            for k in range(-n, n + 1):
                x = 2.0 * spacing * np.sqrt(i * i + j * j + k * k) / support  # x in [0, 2): q = r / h
                if x < 1.0:
                    total += 1.0 - 1.5 * x * x + 0.75 * x ** 3
                elif x < 2.0:
                    total += 0.25 * (2.0 - x) ** 3
    return total


def test_keywords_are_the_settings_table(tmp_path):
    table = metaray.settings()
    keywords = [name for name, entry in table.items()]
    assert len(keywords) > 40
    # Every keyword of the table reaches the table's type check: a value of no type it takes is
    # refused naming that keyword, never as an unknown keyword.
    for keyword in keywords:
        if keyword in ("particles",):
            continue
        keywords_given = dict(width=8, height=6, backend="cpu")
        keywords_given[keyword] = {"a": 1}
        with pytest.raises((ValueError, TypeError), match=rf"^{keyword}\b"):
            metaray.render(np.zeros((1, 3)), 1.0, **keywords_given)
    assert table["smoothing_length"]["default"] == "2"
    # A value of the wrong type is refused in the table's words, naming the keyword.
    with pytest.raises(ValueError, match=r"^width = 1\.5: invalid type: floating point `1\.5`, expected u32"):
        metaray.render(np.zeros((1, 3)), 1.0, width=1.5)
    with pytest.raises(ValueError, match=r"transparency = 2: must be between 0 and 1"):
        metaray.render(np.zeros((1, 3)), 1.0, transparency=2.0)
    # A number the job copies into the scene reaches it as the CLI's flag does: the same bytes.
    write_csv(tmp_path / "one.csv", np.zeros((1, 3)), np.ones(1))
    out = cli("render", "--particles", tmp_path / "one.csv", "--transparency", "0.9", "--backend", "cpu",
              "--width", 24, "--height", 18, "-o", "glass.png", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    glass = metaray.render(np.zeros((1, 3)), 1.0, width=24, height=18, backend="cpu", transparency=0.9)
    opaque = metaray.render(np.zeros((1, 3)), 1.0, width=24, height=18, backend="cpu")
    np.testing.assert_array_equal(metaray.to_srgb8(glass)[..., :3], png(tmp_path / "glass.png"))
    assert not np.array_equal(metaray.to_srgb8(opaque)[..., :3], png(tmp_path / "glass.png"))


def test_scales_and_rotations_make_ellipsoids_as_the_clis_csv_columns(tmp_path):
    """render(scales=, rotations=) means what a CSV's sx, sy, sz and qw, qx, qy, qz mean: the
    same picture as the CLI's, and not the spheres'."""
    positions = np.array([[0, 0, 0], [1.2, 0.3, 0]], dtype=np.float32)
    radii = np.array([1.0, 1.0], dtype=np.float32)
    scales = np.array([[2.0, 0.5, 0.7], [0.6, 1.5, 0.8]], dtype=np.float32)
    rotations = np.array([[0.9, 0.3, 0.2, 0.1], [0.5, -0.5, 0.5, 0.5]], dtype=np.float32)
    look = dict(width=64, height=48, camera_pos=[0, 1, 9], look_at=[0, 0, 0])
    ours = metaray.render(positions, radii, scales=scales, rotations=rotations, backend="cpu", **look)
    spheres = metaray.render(positions, radii, backend="cpu", **look)
    assert np.abs(ours - spheres).mean() > 0.01
    rows = ["x,y,z,radius,sx,sy,sz,qw,qx,qy,qz"] + [
        ",".join(str(float(v)) for v in [*p, r, *s, *q])
        for p, r, s, q in zip(positions, radii, scales, rotations)
    ]
    (tmp_path / "e.csv").write_text("\n".join(rows) + "\n")
    out = cli("render", "--particles", "e.csv", "--backend", "cpu", "--width", 64, "--height", 48,
              "--camera-pos", "0,1,9", "--look-at", "0,0,0", "-o", "e.png", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert np.array_equal(png(tmp_path / "e.png")[..., :3], metaray.to_srgb8(ours)[..., :3])
    with pytest.raises(ValueError, match=r"scales\[1\]"):
        metaray.render(positions, radii, scales=np.array([[1, 1, 1], [1, -1, 1]], dtype=np.float32))
    with pytest.raises(ValueError, match=r"rotations\[0\]"):
        metaray.render(positions, radii, rotations=np.zeros((2, 4), dtype=np.float32))
    # The file read back draws the same ellipsoids: its columns are the ellipsoids' too.
    read = metaray.render(metaray.read_particles(tmp_path / "e.csv"), backend="cpu", **look)
    np.testing.assert_array_equal(metaray.to_srgb8(read), metaray.to_srgb8(ours))
    partial = metaray.read_particles(tmp_path / "e.csv")
    del partial.attributes["sz"]
    with pytest.raises(ValueError, match="sx, sy, sz"):
        metaray.render(partial, backend="cpu", **look)


def test_keyword_errors_are_value_errors_naming_the_keyword():
    """Bad keywords are ValueErrors naming them, not OverflowError or a silent no-op; a constant
    environment may be a triple, as ``background`` is."""
    positions = np.array([[0, 0, 0], [1.2, 0.3, 0]], dtype=np.float32)
    radii = np.array([1.0, 1.0], dtype=np.float32)
    tiny = dict(width=16, height=12, backend="cpu")
    with pytest.raises(ValueError, match=r"threads = -1"):
        metaray.render(positions, radii, threads=-1, **tiny)
    # Anisotropic kernels are for spherical particles: with scales they did nothing.
    with pytest.raises(ValueError, match="ellipsoids already"):
        metaray.render(positions, radii, scales=np.ones((2, 3), dtype=np.float32),
                       anisotropic=True, **tiny)
    with pytest.raises(ValueError, match=r"particle_radius = 0\.1:"):
        metaray.render(positions, scales=np.ones((2, 3), dtype=np.float32), particle_radius=0.1,
                       **tiny)
    triple = metaray.render(positions, radii, integrator="path", environment=(0.5, 0.5, 0.5),
                            spp=2, **tiny)
    text = metaray.render(positions, radii, integrator="path", environment="0.5,0.5,0.5",
                          spp=2, **tiny)
    assert np.array_equal(triple, text)
    with pytest.raises(ValueError, match="from 0 to 1e20"):
        metaray.render(positions, radii, integrator="path", environment=(3e38, 1, 1), **tiny)


def test_velocities_blur_as_a_files_velocity_attribute(tmp_path):
    """render(velocities=, shutter=) blurs the balls as the CLI blurs a file's `velocity`: the
    arrays, the particles read from the file and the file rendered by path agree bit for bit."""
    fluid = ROOT / "tests" / "data" / "ParticleData_Fluid_5.vtk"
    look = dict(particle_radius=0.025, width=48, height=36, backend="cpu")
    blur = dict(shutter=1.0, frame_interval=0.5)
    # (SPH units: particle_radius sets every support, whatever radius the file is read with.)
    particles = metaray.read_particles(fluid, radius=0.1)
    by_file = metaray.render_file(fluid, **look, **blur)
    by_particles = metaray.render(particles, **look, **blur)
    by_arrays = metaray.render(
        particles.positions, velocities=particles.attributes["velocity"], **look, **blur
    )
    still = metaray.render(particles, **look)
    assert np.array_equal(by_file, by_particles)
    assert np.array_equal(by_file, by_arrays)
    assert np.abs(by_file - still).mean() > 1e-3
    bad = np.array(particles.attributes["velocity"], dtype=np.float32)
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"velocities\[3\]"):
        metaray.render(particles.positions, velocities=bad, **look, **blur)
    with pytest.raises(ValueError, match="velocit"):
        metaray.render(particles.positions, **look, **blur)
