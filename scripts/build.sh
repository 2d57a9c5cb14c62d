#!/usr/bin/env bash
# Configures and builds mapdiff (Release) in build/; binaries land in build/bin/, the Python
# module in build/python/. The Python is Debian's (/usr/bin/python3, where python3-numpy and
# python3-pytest are), named here as well as defaulted in CMakeLists.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DPython3_EXECUTABLE=/usr/bin/python3 "$@" >/dev/null
cmake --build build -j"$(nproc)"
