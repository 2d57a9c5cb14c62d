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
  libtsl-hopscotch-map-dev liblzf-dev libembree-dev liboctomap-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  pybind11-dev python3-dev python3-numpy python3-pytest
  # ROS 1 (ros/): rosbag and roscpp, the message headers ros/ uses, ament_package for the
  # configure step of rosbag's CMake config, roscore and ROS's Python PointCloud2 code for the
  # tests. Not ros-desktop-dev: that brings rviz, Qt and OGRE, which nothing here needs.
  librosbag-dev libroscpp-dev libsensor-msgs-dev libgeometry-msgs-dev libnav-msgs-dev
  libvisualization-msgs-dev libstd-msgs-dev python3-ament-package
  python3-rosbag python3-sensor-msgs python3-roslaunch
)
if [[ "${1:-}" == "--peers" ]]; then
  packages+=(cloudcompare python3-open3d python3-matplotlib libpcl-dev hyperfine)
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
