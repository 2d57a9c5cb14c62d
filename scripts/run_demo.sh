#!/usr/bin/env bash
# The main job on a fresh Debian 12 machine: install, build, run `mapdiff demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh -DMAPDIFF_BUILD_TESTS=OFF -DMAPDIFF_BUILD_BENCH=OFF
build/bin/mapdiff demo "$@"
