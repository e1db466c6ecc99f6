#!/usr/bin/env bash
# The GPU benchmark: builds metaray in release (or uses a carried target/release/metaray where
# the machine has no Rust toolchain), prints the build table (the BVH built on the device against
# the CPU's), then animates the three paper demos at their full sizes and effects (paper-1k
# 640×480 1 spp; paper-3k and paper-200k 1600×1200 4 spp; shadows and 3 mirror levels) and
# sparse-1m (1 M balls, 640×480, shadows) for FRAMES frames each, with the BVH rebuilt every
# frame on the CPU and on the device, pipelined and sequential, and prints Markdown tables for
# docs/performance.md. Needs a hardware GPU
# (pass --allow-software to try it on llvmpipe). Runs in well under 5 minutes on an H100.
#
#   bench/gpu.sh                  # 60 frames per demo and mode
#   FRAMES=30 DEMOS=paper-1k,paper-3k bench/gpu.sh --builds gpu
set -euo pipefail
cd "$(dirname "$0")/.."
frames="${FRAMES:-60}"
demos="${DEMOS:-paper-1k,paper-3k,paper-200k,sparse-1m}"
if command -v cargo >/dev/null 2>&1; then
  cargo build --release --locked -p metaray-cli >&2
fi
binary=target/release/metaray
if [ ! -x "$binary" ]; then
  echo "bench/gpu.sh: no cargo here and no $binary to run; build it first (cargo build --release)" >&2
  exit 2
fi
echo "machine: $(uname -sm), $(nproc) cores; $(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>/dev/null || echo 'no nvidia-smi')"
# Mesa's device-select layer prints a Wayland error without a display; harmless, silenced.
export NODEVICE_SELECT=1
exec "$binary" bench-gpu --frames "$frames" --demos "$demos" "$@"
