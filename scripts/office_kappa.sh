#!/usr/bin/env bash
# gmm-sdp's kappa on the simulated office, seeds 1 to 3, person / box / cylinder, in both
# directions (docs/reproduction.md, Office): "new" scores the scan side of each scan against the
# reference (true poses); "gone" swaps roles (the scan, moved to the world frame, as the
# reference; the reference as the scan) and scores the reference side among its observed points.
# Both runs are told where each cloud was scanned from (reference_origin, --scan-pose).
# Each argument is one configuration, comma-separated key=value parameters of gmm-sdp; the seeds
# are OFFICE_KAPPA_SEEDS (default "1 2 3"; 4 to 6 are the held-out ones). Usage:
#   [OFFICE_KAPPA_SEEDS="4 5 6"] scripts/office_kappa.sh BUILD_DIR CONFIG... (e.g. build tile_size_m=0)
set -euo pipefail
mapdiff=$1/bin/mapdiff
shift
work=${OFFICE_KAPPA_DIR:-/tmp/mapdiff_office_kappa}
mkdir -p "$work"
py=/usr/bin/python3
read -r -a seeds <<<"${OFFICE_KAPPA_SEEDS:-1 2 3}"

# world SCAN "TUM POSE LINE" OUT: the scan in the world frame with its labels (the reference of
# the swapped run). kappa PREDICTION TRUTH: kappa of `change` among the points with observed = 1.
cat >"$work/office_tools.py" <<'PY'
import sys, numpy as np

def read_ply(path):
    types = {'float': '<f4', 'double': '<f8', 'int': '<i4', 'uint': '<u4', 'uchar': 'u1'}
    with open(path, 'rb') as f:
        props, n = [], 0
        while True:
            l = f.readline().decode().strip()
            if l.startswith('element vertex'): n = int(l.split()[2])
            elif l.startswith('property'): _, t, name = l.split(); props.append((name, types[t]))
            elif l == 'end_header': break
        return np.frombuffer(f.read(), dtype=np.dtype(props), count=n)

def pose(line):
    v = [float(x) for x in line.split()]
    t, (qx, qy, qz, qw) = np.array(v[1:4]), v[4:8]
    R = np.array([[1-2*(qy*qy+qz*qz), 2*(qx*qy-qz*qw), 2*(qx*qz+qy*qw)],
                  [2*(qx*qy+qz*qw), 1-2*(qx*qx+qz*qz), 2*(qy*qz-qx*qw)],
                  [2*(qx*qz-qy*qw), 2*(qy*qz+qx*qw), 1-2*(qx*qx+qy*qy)]])
    return R, t

def write_ply(out, xyz, change=None):
    cols = [('x', '<f4'), ('y', '<f4'), ('z', '<f4')] + ([('change', 'u1')] if change is not None else [])
    o = np.zeros(len(xyz), dtype=cols)
    o['x'], o['y'], o['z'] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if change is not None: o['change'] = change
    head = ("ply\nformat binary_little_endian 1.0\nelement vertex %d\n" % len(o) +
            "".join("property %s %s\n" % ('float' if t == '<f4' else 'uchar', n) for n, t in cols) +
            "end_header\n")
    open(out, 'wb').write(head.encode() + o.tobytes())

def xyz(s):
    return np.stack([s['x'], s['y'], s['z']], 1).astype(float)

def world(scan, pose_line, out):
    s, (R, t) = read_ply(scan), pose(pose_line)
    write_ply(out, xyz(s) @ R.T + t, s['change'])

def local(cloud, pose_line, out):
    s, (R, t) = read_ply(cloud), pose(pose_line)
    write_ply(out, (xyz(s) - t) @ R)

def kappa(prediction, truth):
    p, t = read_ply(prediction), read_ply(truth)
    v = (p['observed'] == 1) & np.isfinite(p['x'])
    a, b = p['change'][v] == 1, t['change'][v] == 1
    po = (a == b).mean()
    pe = a.mean() * b.mean() + (1 - a.mean()) * (1 - b.mean())
    print('%.2f' % ((po - pe) / (1 - pe) if pe < 1 else 0.0))

{'world': world, 'local': local, 'kappa': kappa}[sys.argv[1]](*sys.argv[2:])
PY
to_world() { "$py" "$work/office_tools.py" world "$@"; }
observed_kappa() { "$py" "$work/office_tools.py" kappa "$@"; }

for s in "${seeds[@]}"; do
  d=$work/seed$s
  [[ -f $d/truth.json ]] || "$mapdiff" simulate --scenario office --seed "$s" --output "$d" >/dev/null
  for k in 0 1 2; do
    [[ -f $d/world_$k.ply ]] || to_world "$d/scans/00000$k.ply" "$(sed -n $((k + 1))p "$d/poses_true.txt")" "$d/world_$k.ply"
  done
  # The reference in its station's frame, so that the swapped run knows where it was scanned from.
  [[ -f $d/reference_local.ply ]] || "$py" "$work/office_tools.py" local "$d/reference.ply" "$(sed -n 1p "$d/stations.txt")" "$d/reference_local.ply"
done
for cfg in "$@"; do
  sets=()
  for kv in ${cfg//,/ }; do sets+=(--set "$kv"); done
  new="new:" gone="gone:"
  for s in "${seeds[@]}"; do
    d=$work/seed$s
    for k in 0 1 2; do
      pose="$(sed -n $((k + 1))p "$d/poses_true.txt" | cut -d' ' -f2-8)"
      station="$(sed -n 1p "$d/stations.txt" | cut -d' ' -f2-8)"
      # Where each reference was scanned from (the veil filter needs the rays).
      "$mapdiff" detect --method gmm-sdp --reference "$d/reference.ply" --scan "$d/scans/00000$k.ply" \
        --scan-pose "$pose" --threads 1 --set removed=false "${sets[@]}" \
        --set "reference_origin=$(echo "$station" | cut -d' ' -f1-3)" --output "$work/new.ply" 2>/dev/null
      kappa=$("$mapdiff" eval --prediction "$work/new.ply" --truth "$d/scans/00000$k.ply" |
        "$py" -c 'import json,sys; print("%.2f" % json.load(sys.stdin)["kappa"])')
      new="$new $kappa"
      "$mapdiff" detect --method gmm-sdp --reference "$d/world_$k.ply" --scan "$d/reference_local.ply" \
        --scan-pose "$station" --threads 1 "${sets[@]}" --set "reference_origin=$(echo "$pose" | cut -d' ' -f1-3)" \
        --output "$work/swapped.ply" --removed "$work/gone.ply" 2>/dev/null
      gone="$gone $(observed_kappa "$work/gone.ply" "$d/world_$k.ply")"
    done
    new="$new |" gone="$gone |"
  done
  echo "$cfg"
  echo "  $new"
  echo "  $gone"
done
