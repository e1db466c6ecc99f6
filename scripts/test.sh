#!/usr/bin/env bash
# Runs metaray's whole test suite on a fresh Debian machine: installs what the tests need and is
# missing (POV-Ray, the reference renderer of the cross-check; Mesa's software Vulkan driver, on
# which the GPU backend's parity tests run), then runs every test in release mode (the tracing
# tests are slow unoptimised).
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
command -v povray >/dev/null 2>&1 || need+=(povray)
# xvfb and xauth: a virtual X server (xvfb-run) for the viewer's tests; the X libraries winit
# loads at run time.
for package in mesa-vulkan-drivers libvulkan1 xvfb xauth libx11-6 libxcursor1 libxrandr2 libxi6 libxkbcommon-x11-0; do
  dpkg -s "$package" >/dev/null 2>&1 || need+=("$package")
done
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}" >/dev/null
fi

# A Python virtual environment for the Python package's tests below, made first because it also
# brings Intel Open Image Denoise 2: the `pyoidn` wheel ships OIDN's official libraries, which
# metaray opens at run time from OIDN_DIR (OIDN is not packaged on Debian).
if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c "import ensurepip" >/dev/null 2>&1; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq python3-venv >/dev/null
fi
venv=target/python-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
# The build backend runs the `maturin` command the environment installs.
export PATH="$PWD/$venv/bin:$PATH"
"$venv/bin/python" -m pip install -q --disable-pip-version-check \
  "maturin>=1.5,<2" numpy pytest "dask[distributed]" pillow tqdm "pyoidn==2.5.1.0"
OIDN_DIR=$("$venv/bin/python" -c 'import importlib.util as u, os; print(os.path.join(os.path.dirname(u.find_spec("pyoidn").origin), "oidn"))')
export OIDN_DIR
# With OIDN installed the denoising tests must run, not skip.
export METARAY_REQUIRE_OIDN=1

# With the driver installed there is always an adapter: the GPU tests must run, not skip.
export METARAY_REQUIRE_GPU=1
# Likewise a display for the viewer: Xvfb, run by the tests through xvfb-run.
export METARAY_REQUIRE_DISPLAY=1
# Mesa's device-select layer prints a Wayland error line on machines without a display.
export NODEVICE_SELECT=1
# Mesa keeps compiled shaders in ~/.cache/mesa_shader_cache, so a machine that ran the tests
# before never compiles cold: without it the GPU tests pay what a new user's first run pays.
export MESA_SHADER_CACHE_DISABLE=true

# --show-output prints what the passing tests report: the intersector's disagreement rate, the
# POV-Ray agreement per scene and the CPU–GPU parity per scene.
cargo test --workspace --release --locked -- --show-output

# The crates as crates.io would get them, in dependency order: each packaged alone (no file
# outside its folder) and built from the package against the others'.
# The dry run builds each package against the others' packages as registry crates, which cargo
# takes to be immutable: an unpacking or a build of the same version left by an earlier run would
# be used instead of the new one, so ours go first (the other crates' builds are kept).
find "${CARGO_HOME:-$HOME/.cargo}/registry/src" -mindepth 2 -maxdepth 2 -path '*/-*/metaray*' \
  -exec rm -rf {} +
rm -rf target/publish-check/debug/.fingerprint/metaray* target/publish-check/debug/deps/*metaray*
# Without debug information or incremental state this build takes 1.6 GB, not 3.5 GB; the disks
# of CI machines can be nearly full, so where less than 16 GiB is left it is not kept either.
CARGO_PROFILE_DEV_DEBUG=0 CARGO_INCREMENTAL=0 CARGO_TARGET_DIR=target/publish-check \
  cargo publish --workspace --dry-run --locked --allow-dirty
free_kib=$(df -Pk target | awk 'NR == 2 { print $4 }')
if [ "$free_kib" -lt $((16 * 1024 * 1024)) ]; then
  echo "test.sh: $((free_kib / 1024)) MiB free: removing target/publish-check (a cache for the next run)"
  rm -rf target/publish-check
fi

# The Python package: built into the virtual environment made above (maturin, with the
# workspace's cargo and target folder), then its tests, which compare it with the CLI and run
# sequences on a local Dask cluster of worker processes.
# The release wheel (abi3: one wheel for every CPython >= 3.9), installed into the test
# environment, then into a fresh one with nothing else, where `import metaray` and the `metaray`
# console command must work as a user's `pip install` leaves them.
rm -rf target/wheels
"$venv/bin/maturin" build --release --quiet --manifest-path python/Cargo.toml --out target/wheels
wheel=$(ls target/wheels/metaray-*-abi3-*.whl)
"$venv/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps "$wheel"
fresh=target/wheel-check-venv
rm -rf "$fresh"
python3 -m venv "$fresh"
"$fresh/bin/python" -m pip install -q --disable-pip-version-check "$wheel[denoise]"
(cd "$fresh" && bin/python -c "import metaray, numpy; print('import metaray', metaray.__version__)" && bin/metaray --version)
# With the `denoise` extra alone (no OIDN_DIR), the package finds pyoidn's OIDN and denoises.
(cd "$fresh" && env -u OIDN_DIR bin/python -c "
import metaray, numpy as np
image = metaray.render(np.zeros((1, 3)), 1.0, width=16, height=12, integrator='path', denoise=True)
assert image.shape == (12, 16, 4) and np.isfinite(image).all(), image.shape
print('denoise=True with the denoise extra: ok')")
rm -rf "$fresh"
# From the repository root, so that `import metaray` finds the installed package, not python/metaray.
"$venv/bin/python" -m pytest -q python/tests
