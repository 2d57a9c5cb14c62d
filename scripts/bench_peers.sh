#!/usr/bin/env bash
# Side-by-side timings of mapdiff's c2c and xor against their peers, on the same files in the same
# run: Open3D compute_point_cloud_distance and CloudCompare C2C for c2c, PCL's octree change
# detector for xor. Also checks that the answers agree. See docs/benchmarks.md.
#
#   scripts/bench_peers.sh OUTPUT_DIR [POINTS=1000000] [RUNS=5]
#
# Needs a Release build with the bench targets (build/bin/mapdiff, bench_make_pair and, with PCL,
# pcl_octree_change); MAPDIFF_BUILD=DIR picks another build folder. Runs are interleaved (run 1 of
# every tool, then run 2, ...) so that load from other processes spreads over all tools.
set -euo pipefail

if [[ $# -lt 1 || $# -gt 3 ]]; then
    sed -n '5p' "$0" >&2
    exit 2
fi
root=$(cd "$(dirname "$0")/.." && pwd)
build=${MAPDIFF_BUILD:-$root/build}
out=$(mkdir -p "$1" && cd "$1" && pwd)
points=${2:-1000000}
runs=${3:-5}
threshold=0.1  # c2c threshold_m and xor voxel_size_m: both mapdiff defaults
voxel=0.1
python=/usr/bin/python3  # Debian's, which sees python3-open3d
peers=$root/scripts/peers

mapdiff=$build/bin/mapdiff
grep -q '^CMAKE_BUILD_TYPE:STRING=Release$' "$build/CMakeCache.txt" ||
    { echo "bench_peers: $build is not a Release build" >&2; exit 1; }
for tool in "$mapdiff" "$build/bin/bench_make_pair" /usr/bin/time; do
    [[ -x $tool ]] || { echo "bench_peers: missing $tool" >&2; exit 1; }
done
have_pcl=0; [[ -x $build/bin/pcl_octree_change ]] && have_pcl=1
have_o3d=0; $python -c 'import open3d' 2>/dev/null && have_o3d=1
have_cc=0; command -v CloudCompare >/dev/null && have_cc=1

mkdir -p "$out/data" "$out/reports" "$out/logs" "$out/cloudcompare"
"$build/bin/bench_make_pair" "$out/data" "$points" | tee "$out/logs/make_pair.txt"
ref=$out/data/reference.ply scan=$out/data/scan.ply
# CloudCompare names its output after the compared cloud and writes it beside it.
cp "$scan" "$out/cloudcompare/scan.ply"

# measure TOOL RUN CMD...: one run under /usr/bin/time -v; appends wall seconds, peak RSS, rc.
measure() {
    local tool=$1 run=$2; shift 2
    local log=$out/logs/${tool}_$run rc=0 t0 t1
    t0=$(date +%s%N)
    /usr/bin/time -v -o "$log.time" "$@" >"$log.out" 2>"$log.err" || rc=$?
    t1=$(date +%s%N)
    local rss; rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$log.time")
    local ms=$(((t1 - t0) / 1000000))
    printf '%s\t%s\t%d.%03d\t%s\t%s\n' "$tool" "$run" $((ms / 1000)) $((ms % 1000)) "${rss:-0}" \
        "$rc" >>"$out/runs.tsv"
    [[ $rc == 0 ]] || echo "bench_peers: $tool run $run failed, see $log.err" >&2
}

detect=("$mapdiff" detect --reference "$ref" --scan "$scan")  # then --method, --output, ...

printf 'tool\trun\twall_s\tmax_rss_kb\trc\n' >"$out/runs.tsv"
{
    echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2-), $(nproc) cores"
    echo "date: $(date -u +%FT%TZ)"
    echo "mapdiff: $(git -C "$root" rev-parse --short HEAD) ($(git -C "$root" status --porcelain \
        -- src | wc -l) modified files under src/)"
    echo "points: $points, runs: $runs, threshold/voxel: $threshold/$voxel m"
} | tee "$out/logs/environment.txt"

for run in $(seq 1 "$runs"); do
    echo "run $run of $runs" >&2
    measure mapdiff_c2c "$run" "${detect[@]}" --method c2c --output "$out/mapdiff_c2c.ply" \
        --report "$out/reports/mapdiff_c2c_$run.json" \
        --set threshold_m=$threshold --set removed=false
    measure mapdiff_c2c_both "$run" "${detect[@]}" --method c2c --output "$out/mapdiff_c2c_both.ply" \
        --report "$out/reports/mapdiff_c2c_both_$run.json" --set threshold_m=$threshold
    if ((have_o3d)); then
        measure open3d_c2c "$run" $python "$peers/open3d_c2c.py" "$ref" "$scan" "$out/open3d_dist.npy"
        cp "$out/logs/open3d_c2c_$run.out" "$out/reports/open3d_c2c_$run.json"
    fi
    if ((have_cc)); then
        measure cloudcompare_c2c "$run" env QT_QPA_PLATFORM=offscreen CloudCompare -SILENT \
            -NO_TIMESTAMP -C_EXPORT_FMT ASC -ADD_HEADER -O "$out/cloudcompare/scan.ply" -O "$ref" \
            -C2C_DIST
    fi
    measure mapdiff_xor "$run" "${detect[@]}" --method xor --output "$out/mapdiff_xor.ply" \
        --report "$out/reports/mapdiff_xor_$run.json" \
        --set voxel_size_m=$voxel --set removed=false
    measure mapdiff_xor_both "$run" "${detect[@]}" --method xor --output "$out/mapdiff_xor_both.ply" \
        --report "$out/reports/mapdiff_xor_both_$run.json" --set voxel_size_m=$voxel
    if ((have_pcl)); then
        measure pcl_octree_change "$run" "$build/bin/pcl_octree_change" "$out/data/reference.pcd" \
            "$out/data/scan.pcd" $voxel "$out/pcl_new.txt"
        cp "$out/logs/pcl_octree_change_$run.out" "$out/reports/pcl_octree_change_$run.json"
    fi
done

$python "$peers/summarize.py" "$out" $threshold $voxel
