#!/usr/bin/env bash
# Runs every method with its defaults on the real pairs of ../shared/data/real and prints a
# markdown table of the fractions flagged (docs/real-data.md); a run over SURVEY_TIMEOUT_S
# (default 120) seconds is stopped and reported as such; SURVEY_METHODS="a b" runs only those;
# SURVEY_SET="k=v k2=v2" adds --set k=v ... to every run (settings of one method). Usage:
#   scripts/real_data_survey.sh [BUILD_DIR=build] [OUT_DIR=/tmp/mapdiff_real]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
mapdiff=${1:-$root/build}/bin/mapdiff
out=${2:-/tmp/mapdiff_real}
real=$root/../shared/data/real
mkdir -p "$out"
# PCL's NDT tutorial guess for room_scan2 -> room_scan1: yaw 0.6931 rad, t = (1.79387, 0.720047, 0).
echo "1.79387 0.720047 0 0 0 0.339476 0.940615" >"$out/room_guess.txt"
[[ -d $real ]] || { echo "real_data_survey: $real is absent" >&2; exit 1; }

# name|reference|scan|extra flags|the reference's sensor origin, where the file does not say it
# (occupancy casts rays from it: the Velodyne and room scans are in their sensor's frame; the
# airborne Autzen survey has no single origin)
pairs=(
  "kinect-static (no change)|$real/pcl-kinect-static/frame_20121214T142255.814212.pcd|$real/pcl-kinect-static/frame_20121214T142256.332395.pcd|"
  "velodyne + relative.txt (static street)|$real/fast_gicp-velodyne/251370668.pcd|$real/fast_gicp-velodyne/251371071.pcd|--scan-pose $real/fast_gicp-velodyne/relative.txt|0 0 0"
  "room, --align ndt from PCL's guess|$real/pcl-room/room_scan1.pcd|$real/pcl-room/room_scan2.pcd|--align ndt --scan-pose $out/room_guess.txt|0 0 0"
  "autzen BMX 2010 -> 2023 (real change)|$real/pdal-autzen/autzen-bmx-2010.las|$real/pdal-autzen/autzen-bmx-2023.las|"
)
methods=${SURVEY_METHODS:-$("$mapdiff" methods --json | /usr/bin/python3 -c 'import json,sys; print(" ".join(m["name"] for m in json.load(sys.stdin)))')}

echo "| pair | $(echo $methods | sed 's/ / | /g') |"
echo "|---|$(for m in $methods; do printf -- '---|'; done)"
for entry in "${pairs[@]}"; do
  IFS='|' read -r name ref scan extra origin <<<"$entry"
  row="| $name |"
  for m in $methods; do
    report=$out/$(echo "$name" | tr -c 'a-z0-9' '_')_$m.json
    removed="--removed $out/removed.ply"
    [[ $m == m3c2 ]] && removed=""
    read -r -a args <<<"$extra"
    [[ $m == occupancy && -n $origin ]] && args+=(--set "reference_origin=$origin")
    for kv in ${SURVEY_SET:-}; do args+=(--set "$kv"); done
    if timeout "${SURVEY_TIMEOUT_S:-120}" "$mapdiff" detect --method "$m" --reference "$ref" --scan "$scan" "${args[@]}" \
        --output "$out/out.ply" $removed --report "$report" 2>"$out/err.txt"; then
      cell=$(/usr/bin/python3 - "$report" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
n = r.get("output_points", r["scan_points"]) - r.get("scan_nonfinite_points", 0)
s = "%.1f %% new" % (100.0 * r["scan_changed"] / max(n, 1))
if "reference_changed" in r:
    s += ", %.1f %% gone" % (100.0 * r["reference_changed"] / max(r["reference_entries"], 1))
print(s)
PY
)
    else
      rc=$?
      if [[ $rc == 124 ]]; then cell="over ${SURVEY_TIMEOUT_S:-120} s"
      else cell="error: $(head -c 120 "$out/err.txt")"; fi
    fi
    row="$row $cell |"
  done
  echo "$row"
done
