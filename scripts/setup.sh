#!/usr/bin/env bash
# Installs what mapdiff needs to build and test on Debian 12, from Debian's packages only.
#   scripts/setup.sh          build and test dependencies, ROS 1 included (the bag input of
#                             `mapdiff sequence --bag` and mapdiff_node: a large install, boost
#                             and log4cxx among it)
#   scripts/setup.sh --peers  also the peer tools for docs/benchmarks.md (CloudCompare, Open3D,
#                             PCL: about 1.5 GiB)
set -euo pipefail

packages=(
  build-essential cmake pkg-config clang
  libeigen3-dev libtbb-dev libnanoflann-dev libcli11-dev nlohmann-json3-dev
  libtsl-hopscotch-map-dev liblzf-dev libembree-dev liboctomap-dev libxgboost-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  pybind11-dev python3-dev python3-numpy python3-pytest
  # ROS 1 (ros/): rosbag and roscpp, the message headers ros/ uses, ament_package for the
  # configure step of rosbag's CMake config, roscore and ROS's Python PointCloud2 code for the
  # tests. Not ros-desktop-dev: that brings rviz, Qt and OGRE, which nothing here needs.
  librosbag-dev libroscpp-dev libsensor-msgs-dev libgeometry-msgs-dev libnav-msgs-dev
  libvisualization-msgs-dev libstd-msgs-dev python3-ament-package
  python3-rosbag python3-sensor-msgs python3-roslaunch
  # mapdiff render's PNG, the PNG decoder of its test, the report page's browser test
  libpng-dev libstb-dev chromium
)
# node and npm for the report viewer (web/): Debian's unless some node is there already (a
# NodeSource build ships its own npm, which Debian's npm package would conflict with).
command -v npm >/dev/null || packages+=(nodejs npm)
if [[ "${1:-}" == "--peers" ]]; then
  # (python3-scipy: the analysis scripts scripts/room_overlap.py and gmm_office_misses.py)
  packages+=(cloudcompare python3-open3d python3-matplotlib python3-scipy libpcl-dev hyperfine)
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

# The report viewer's npm packages (three, bundled into mapdiff report pages; esbuild, which bundles
# it; playwright-core, which drives chromium in tests/report/), exactly as web/package-lock.json
# pins them. Needs the npm registry once; later runs reuse web/node_modules.
web="$(dirname "$0")/../web"
if command -v npm >/dev/null; then
  if [[ ! -d "$web/node_modules" || "$web/package-lock.json" -nt "$web/node_modules" ]]; then
    echo "setup: npm ci in web/" >&2
    (cd "$web" && npm ci --no-audit --no-fund --loglevel=error)
  fi
else
  echo "setup: npm not found: mapdiff report will be built without its viewer" >&2
fi
