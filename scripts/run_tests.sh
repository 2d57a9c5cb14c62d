#!/usr/bin/env bash
# Installs, builds everything (Release, warnings as errors) and runs the whole test suite, then
# runs each reader's fuzzer for a short time when clang is there (FUZZ_SECONDS, default 20).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh -DMAPDIFF_BUILD_TESTS=ON -DMAPDIFF_BUILD_BENCH=ON -DMAPDIFF_WERROR=ON
(cd build && ctest --output-on-failure -j"$(nproc)")
if command -v clang++ >/dev/null && [[ -x scripts/fuzz.sh ]]; then
  scripts/fuzz.sh "${FUZZ_SECONDS:-20}"
fi
