#!/usr/bin/python3
"""Where the scan points that gmm-sdp flags new on a real pair lie (docs/reproduction.md, "The
room pair, traced"). Needs numpy, scipy and open3d (/usr/bin/python3). Usage:
    scripts/gmm_room_trace.py REFERENCE.pcd OUTPUT.ply POSE [MIN_RANGE_M=0.5]
OUTPUT.ply is `mapdiff detect --output` for the scan placed by POSE (a 4x4 matrix file, as
--scan-pose takes it); the reference's sensor is at its origin (the room PCDs' frame). Prints the
flagged points within MIN_RANGE_M of the scan's sensor (its own platform), then the others by
what the reference's sensor saw along their ray (its returns within 1 deg, those of the
reference's own platform left out): none; a return nearer by more than 0.1 m (the point is
hidden from the reference); every return farther by more than 0.1 m (the reference saw free
space there); else a return within 0.1 m of the point's range (on a surface the reference saw).
"""
import sys

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from plyio import read_ply  # noqa: E402  (scripts/plyio.py)


def main():
    ref_path, out_path, pose_path = sys.argv[1:4]
    min_range = float(sys.argv[4]) if len(sys.argv) > 4 else 0.5
    ref = np.asarray(o3d.io.read_point_cloud(ref_path, remove_nan_points=False).points)
    ref = ref[np.isfinite(ref).all(1)]
    T = np.loadtxt(pose_path)
    o = read_ply(out_path)
    local = np.stack([o['x'], o['y'], o['z']], 1).astype(float)
    flagged = (o['change'] == 1) & np.isfinite(local).all(1)
    own = np.linalg.norm(local, axis=1)
    near = flagged & (own < min_range)
    ring = near & (own >= 0.095) & (own < 0.205)  # ranges come in 1 cm steps
    print('%d flagged of %d; %d within %.2f m of the scan\'s sensor (%d at 0.10 to 0.20 m: the base under it)' % (
        flagged.sum(), np.isfinite(local).all(1).sum(), near.sum(), min_range, ring.sum()))
    P = (local @ T[:3, :3].T + T[:3, 3])[flagged & ~near]
    rr = np.linalg.norm(ref, axis=1)
    scene = ref[rr > min_range]
    rs = rr[rr > min_range]
    rays = cKDTree(scene / rs[:, None])
    nearest, _ = cKDTree(scene).query(P)
    r = np.linalg.norm(P, axis=1)
    chord = 2 * np.sin(np.radians(1.0) / 2)
    kinds = []
    for j, idx in enumerate(rays.query_ball_point(P / r[:, None], chord)):
        if not idx:
            kinds.append('no reference return within 1 deg')
        elif rs[idx].min() < r[j] - 0.1:
            kinds.append('hidden from the reference (a return nearer by > 0.1 m)')
        elif rs[idx].min() > r[j] + 0.1:
            kinds.append('the reference saw free space (every return farther)')
        else:
            kinds.append('on a surface the reference saw (a return within 0.1 m)')
    kinds = np.array(kinds)
    for k in np.unique(kinds):
        s = kinds == k
        print('  %-58s %6d  nearest reference point median %.3f m, range from it %.2f m' % (
            k, s.sum(), np.median(nearest[s]), np.median(r[s])))


if __name__ == '__main__':
    main()
