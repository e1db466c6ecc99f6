#!/usr/bin/env bash
# Builds the Embree 3 reference harness (bench/embree_build) used by `metaray bench --embree`.
set -euo pipefail
cd "$(dirname "$0")"
if [ ! -f /usr/include/embree3/rtcore.h ]; then
  sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq libembree-dev >/dev/null
fi
gcc -O2 -o embree_build embree_build.c -lembree3
echo "built bench/embree_build"
