#!/usr/bin/env bash
# Side-by-side timings and accuracy of `mapdiff align` (icp, ndt) against PCL's ICP, GICP and NDT
# and Open3D's point-to-plane ICP, on the real pairs of ../shared/data/real, in the same run.
# See docs/benchmarks.md, section "Alignment against PCL and Open3D".
#
#   scripts/bench_align_peers.sh OUTPUT_DIR [RUNS=5]
#
# Needs a Release build with build/bin/mapdiff and, with PCL, build/bin/pcl_align
# (MAPDIFF_BUILD=DIR picks another build folder). Cases:
#   velodyne      fast_gicp's two Velodyne scans from the identity; truth relative.txt
#   velodyne_off  the same from truth * (yaw 10 deg, roll 2 deg, t = (0.4, -0.3, 0.1) m)
#   room          PCL's two room scans from PCL's NDT-tutorial guess (yaw 0.6931 rad,
#                 t = (1.79387, 0.720047, 0)); no published truth: the reference pose is
#                 mapdiff's precise ICP (1 cm voxels), computed once before the timed runs
# Runs are interleaved (run 1 of every tool on every case, then run 2, ...) so that load from
# other processes spreads over all tools. Each run is under /usr/bin/time -v (peak RSS, CPU).
set -euo pipefail

if [[ $# -lt 1 || $# -gt 2 ]]; then
    sed -n '6p' "$0" >&2
    exit 2
fi
root=$(cd "$(dirname "$0")/.." && pwd)
build=${MAPDIFF_BUILD:-$root/build}
out=$(mkdir -p "$1" && cd "$1" && pwd)
runs=${2:-5}
real=$root/../shared/data/real
python=/usr/bin/python3  # Debian's, which sees python3-open3d
peers=$root/scripts/peers
mapdiff=$build/bin/mapdiff
pcl_align=$build/bin/pcl_align

grep -q '^CMAKE_BUILD_TYPE:STRING=Release$' "$build/CMakeCache.txt" ||
    { echo "bench_align_peers: $build is not a Release build" >&2; exit 1; }
for tool in "$mapdiff" /usr/bin/time; do
    [[ -x $tool ]] || { echo "bench_align_peers: missing $tool" >&2; exit 1; }
done
[[ -d $real/fast_gicp-velodyne && -d $real/pcl-room ]] ||
    { echo "bench_align_peers: the real data is absent under $real" >&2; exit 1; }
have_pcl=0; [[ -x $pcl_align ]] && have_pcl=1
have_o3d=0; $python -c 'import open3d' 2>/dev/null && have_o3d=1

mkdir -p "$out/poses" "$out/reports" "$out/logs"
vel=$real/fast_gicp-velodyne room=$real/pcl-room

# Poses as 4x4 matrix files (every tool reads those).
$python - "$out/poses" "$vel/relative.txt" <<'PY'
import sys
import numpy as np
out, relative = sys.argv[1], sys.argv[2]
def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
def pose(R, t):
    T = np.eye(4); T[:3, :3] = R; T[:3, 3] = t; return T
truth = np.loadtxt(relative).reshape(4, 4)
off = pose(rz(np.radians(10)) @ rx(np.radians(2)), [0.4, -0.3, 0.1])
for name, T in {"identity": np.eye(4), "velodyne_truth": truth,
                "velodyne_off_initial": truth @ off,
                "room_initial": pose(rz(0.6931), [1.79387, 0.720047, 0])}.items():
    np.savetxt(f"{out}/{name}.txt", T, fmt="%.12g")
PY

# case -> reference|scan|initial
declare -A case_ref case_scan case_init
case_ref[velodyne]=$vel/251370668.pcd case_scan[velodyne]=$vel/251371071.pcd
case_init[velodyne]=$out/poses/identity.txt
case_ref[velodyne_off]=$vel/251370668.pcd case_scan[velodyne_off]=$vel/251371071.pcd
case_init[velodyne_off]=$out/poses/velodyne_off_initial.txt
case_ref[room]=$room/room_scan1.pcd case_scan[room]=$room/room_scan2.pcd
case_init[room]=$out/poses/room_initial.txt
cases=(velodyne velodyne_off room)
cp "$out/poses/velodyne_truth.txt" "$out/poses/truth_velodyne.txt"
cp "$out/poses/velodyne_truth.txt" "$out/poses/truth_velodyne_off.txt"

# Settings. mapdiff: defaults (ICP: 0.4, 0.2 and 0.1 m voxel levels, covariances from each
# level's voxels; NDT 0.5 m finest cells); "fine" ICP (0.4 and 0.2 m voxel levels, then 10,000 of
# the scan's own points, covariances from the full-resolution clouds); and the "precise" ICP of
# tests/test_align.cpp (1 cm voxels, 4 levels, 1 m gate floor and kernel, no fine level: the
# setting of the earlier runs, so the room's reference pose is the same), with the fitness gate
# kept at the default 0.3 m (3 default voxels; at 1 cm voxels it would be 3 cm, under which only
# 25 % of the room scan lies and the run would be flagged).
fine=(--set fine_points=10000)
precise=(--set voxel_size_m=0.01 --set levels=4 --set min_correspondence_m=1.0
         --set kernel_scale_m=1.0 --set inlier_distance_m=0.3)
# Peers: both clouds VoxelGrid 0.1 m (mapdiff's finest voxel), 1 m correspondence gate, up to
# 64 iterations, transformation epsilon 1e-6. PCL NDT: PCL's tutorial (resolution 1 m, step 0.1,
# epsilon 0.01, 35 iterations); on the room with its exact filtering (ApproximateVoxelGrid 0.2 m
# of the scan only), on the Velodyne pair with the same 0.1 m VoxelGrid of both as the others.
pcl_common=(voxel=0.1 max_corr=1.0 iterations=64 epsilon=1e-6)
pcl_ndt_room=(voxel=0.2 approximate=1 target_voxel=0 resolution=1.0 step=0.1 epsilon=0.01
              iterations=35)
pcl_ndt_vel=(voxel=0.1 resolution=1.0 step=0.1 epsilon=0.01 iterations=35)
o3d_common=(voxel=0.1 max_corr=1.0 iterations=64 epsilon=1e-6 normal_knn=20)

tools=(mapdiff_icp mapdiff_icp_1t mapdiff_icp_fine mapdiff_icp_fine_1t mapdiff_icp_precise mapdiff_ndt
       mapdiff_ndt_1t)
((have_pcl)) && tools+=(pcl_icp pcl_gicp pcl_ndt pcl_ndt_tight)
((have_o3d)) && tools+=(open3d_icp open3d_gicp)

# command_of TOOL CASE: sets the array cmd to that tool's command line (JSON on stdout).
command_of() {
    local tool=$1 c=$2
    local ref=${case_ref[$c]} scan=${case_scan[$c]} init=${case_init[$c]}
    local md=("$mapdiff" align --reference "$ref" --scan "$scan" --initial "$init" --json
              --allow-unconverged)
    case $tool in
        mapdiff_icp) cmd=("${md[@]}" --method icp) ;;
        mapdiff_icp_1t) cmd=("${md[@]}" --method icp --threads 1) ;;
        mapdiff_icp_fine) cmd=("${md[@]}" --method icp "${fine[@]}") ;;
        mapdiff_icp_fine_1t) cmd=("${md[@]}" --method icp "${fine[@]}" --threads 1) ;;
        mapdiff_icp_precise) cmd=("${md[@]}" --method icp "${precise[@]}") ;;
        mapdiff_ndt) cmd=("${md[@]}" --method ndt) ;;
        mapdiff_ndt_1t) cmd=("${md[@]}" --method ndt --threads 1) ;;
        pcl_icp) cmd=("$pcl_align" icp "$ref" "$scan" "$init" "${pcl_common[@]}") ;;
        pcl_gicp) cmd=("$pcl_align" gicp "$ref" "$scan" "$init" "${pcl_common[@]}") ;;
        pcl_ndt)
            if [[ $c == room ]]; then cmd=("$pcl_align" ndt "$ref" "$scan" "$init" "${pcl_ndt_room[@]}")
            else cmd=("$pcl_align" ndt "$ref" "$scan" "$init" "${pcl_ndt_vel[@]}"); fi ;;
        pcl_ndt_tight)  # the same filtering, run to epsilon 1e-6 or 100 iterations
            if [[ $c == room ]]; then cmd=("$pcl_align" ndt "$ref" "$scan" "$init" "${pcl_ndt_room[@]}"
                epsilon=1e-6 iterations=100)
            else cmd=("$pcl_align" ndt "$ref" "$scan" "$init" "${pcl_ndt_vel[@]}" epsilon=1e-6
                iterations=100); fi ;;
        open3d_icp) cmd=($python "$peers/open3d_icp.py" "$ref" "$scan" "$init" "${o3d_common[@]}") ;;
        open3d_gicp) cmd=($python "$peers/open3d_icp.py" "$ref" "$scan" "$init" method=gicp
                          "${o3d_common[@]}") ;;
        *) echo "bench_align_peers: unknown tool $tool" >&2; exit 1 ;;
    esac
}

# measure TOOL CASE RUN: one run; appends wall s, user+sys s, peak RSS, rc and load to runs.tsv.
measure() {
    local tool=$1 c=$2 run=$3
    local log=$out/logs/${tool}_${c}_$run rc=0 t0 t1 cmd
    command_of "$tool" "$c"
    echo "${cmd[*]}" >"$log.cmd"
    t0=$(date +%s%N)
    /usr/bin/time -v -o "$log.time" "${cmd[@]}" >"$out/reports/${tool}_${c}_$run.json" \
        2>"$log.err" || rc=$?
    t1=$(date +%s%N)
    local rss cpu
    rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$log.time")
    cpu=$(awk -F': ' '/User time/ {u=$2} /System time/ {s=$2} END {printf "%.2f", u + s}' \
        "$log.time")
    local ms=$(((t1 - t0) / 1000000))
    printf '%s\t%s\t%s\t%d.%03d\t%s\t%s\t%s\t%s\n' "$tool" "$c" "$run" $((ms / 1000)) \
        $((ms % 1000)) "$cpu" "${rss:-0}" "$rc" "$(cut -d' ' -f1 /proc/loadavg)" \
        >>"$out/runs.tsv"
    [[ $rc == 0 ]] || echo "bench_align_peers: $tool on $c run $run failed, see $log.err" >&2
}

{
    echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2-), $(nproc) cores"
    echo "date: $(date -u +%FT%TZ)"
    echo "mapdiff: $(git -C "$root" rev-parse --short HEAD) ($(git -C "$root" status --porcelain \
        -- src | wc -l) modified files under src/)"
    echo "runs: $runs, tools: ${tools[*]}"
    echo "load at start: $(cat /proc/loadavg)"
} | tee "$out/logs/environment.txt"

# The room's reference pose: mapdiff's precise ICP (1 cm voxels), run once, untimed. (A
# full-resolution Open3D point-to-plane ICP was tried as an independent reference: with a 1 cm
# gate it keeps about 1 % of the points as inliers and takes a minute; not a usable oracle.)
echo "reference pose for room: mapdiff precise ICP" >&2
"$mapdiff" align --reference "${case_ref[room]}" --scan "${case_scan[room]}" \
    --initial "${case_init[room]}" --method icp "${precise[@]}" \
    --output-pose "$out/poses/truth_room.txt" >"$out/logs/room_truth.txt"
echo "mapdiff_icp_precise" >"$out/poses/truth_room.source"

printf 'tool\tcase\trun\twall_s\tcpu_s\tmax_rss_kb\trc\tload\n' >"$out/runs.tsv"
for run in $(seq 1 "$runs"); do
    echo "run $run of $runs ($(cut -d' ' -f1-3 /proc/loadavg))" >&2
    for c in "${cases[@]}"; do
        for tool in "${tools[@]}"; do
            measure "$tool" "$c" "$run"
        done
    done
done
echo "load at end: $(cat /proc/loadavg)" | tee -a "$out/logs/environment.txt"

$python "$peers/summarize_align.py" "$out"
