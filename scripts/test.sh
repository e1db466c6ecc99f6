#!/usr/bin/env bash
# Runs metaray's whole test suite on a fresh Debian machine: installs what the tests need and is
# missing (POV-Ray, the reference renderer of the cross-check; Mesa's software Vulkan driver, on
# which the GPU backend's parity tests run), then runs every test in release mode (the tracing
# tests are slow unoptimised).
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
command -v povray >/dev/null 2>&1 || need+=(povray)
for package in mesa-vulkan-drivers libvulkan1; do
  dpkg -s "$package" >/dev/null 2>&1 || need+=("$package")
done
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}" >/dev/null
fi

# With the driver installed there is always an adapter: the GPU tests must run, not skip.
export METARAY_REQUIRE_GPU=1
# Mesa's device-select layer prints a Wayland error line on machines without a display.
export NODEVICE_SELECT=1

# --show-output prints what the passing tests report: the intersector's disagreement rate, the
# POV-Ray agreement per scene and the CPU–GPU parity per scene.
cargo test --workspace --release --locked -- --show-output
