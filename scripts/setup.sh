#!/usr/bin/env bash
# Installs what mapdiff needs to build and test on Debian 12, from Debian's packages only.
#   scripts/setup.sh          build and test dependencies
#   scripts/setup.sh --peers  also the peer tools for docs/benchmarks.md (CloudCompare, Open3D,
#                             PCL: about 1.5 GiB)
set -euo pipefail

packages=(
  build-essential cmake pkg-config clang
  libeigen3-dev libtbb-dev libnanoflann-dev libcli11-dev nlohmann-json3-dev
  libtsl-hopscotch-map-dev liblzf-dev libembree-dev liboctomap-dev libxgboost-dev
  libgtest-dev libgmock-dev libbenchmark-dev
)
if [[ "${1:-}" == "--peers" ]]; then
  packages+=(cloudcompare python3-open3d python3-numpy python3-matplotlib libpcl-dev hyperfine)
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo=""
  [[ $(id -u) -ne 0 ]] && sudo="sudo"
  echo "setup: installing ${missing[*]}" >&2
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
