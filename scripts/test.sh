#!/usr/bin/env bash
# Runs metaray's whole test suite on a fresh Debian machine: installs what the tests need and is
# missing (POV-Ray, the reference renderer of the cross-check), then runs every test in release
# mode (the tracing tests are slow unoptimised).
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
command -v povray >/dev/null 2>&1 || need+=(povray)
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}" >/dev/null
fi

# --show-output prints what the passing tests report: the intersector's disagreement rate and the
# POV-Ray agreement per scene.
cargo test --workspace --release --locked -- --show-output
