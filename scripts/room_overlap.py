#!/usr/bin/python3
"""Where c2c's flags on an aligned pair come from (docs/real-data.md, pcl-room).

usage: scripts/room_overlap.py SCAN_OUTPUT.ply REFERENCE_REMOVED.ply POSE.txt

SCAN_OUTPUT.ply / REFERENCE_REMOVED.ply: `mapdiff detect --output` / `--removed` (binary PLY, scan
points in the scan's own frame); POSE.txt: the 4x4 scan -> reference pose used. Prints the
distance bins of the posed scan to the distinct reference points, the overlap share (within
0.3 m), c2c's flags inside it at several thresholds and the reference spacing at the flags.
Needs Debian's python3-numpy and python3-scipy.
"""
import sys

import numpy as np
from scipy.spatial import cKDTree

TYPES = {"float": "<f4", "double": "<f8", "uchar": "u1", "int": "<i4", "uint": "<u4"}


def load_xyz(path):
    data = open(path, "rb").read()
    end = data.index(b"end_header\n")
    props = [l.split() for l in data[:end].decode().splitlines() if l.startswith("property")]
    rows = np.frombuffer(data[end + 11:], dtype=np.dtype([(p[2], TYPES[p[1]]) for p in props]))
    return np.stack([rows["x"], rows["y"], rows["z"]], 1).astype(float)


def main():
    scan, ref = load_xyz(sys.argv[1]), load_xyz(sys.argv[2])
    pose = np.loadtxt(sys.argv[3])
    scan = scan @ pose[:3, :3].T + pose[:3, 3]
    ref_u, scan_u = np.unique(ref, axis=0), np.unique(scan, axis=0)
    print(f"distinct points: scan {len(scan_u)} of {len(scan)}, reference {len(ref_u)} of {len(ref)}")
    ref_tree = cKDTree(ref_u)
    spacing = ref_tree.query(ref_u, k=2)[0][:, 1]
    scan_spacing = cKDTree(scan_u).query(scan_u, k=2)[0][:, 1]
    print("reference spacing median %.3f p90 %.3f m; scan median %.3f p90 %.3f m" %
          (np.median(spacing), np.percentile(spacing, 90), np.median(scan_spacing),
           np.percentile(scan_spacing, 90)))
    d, idx = ref_tree.query(scan)
    for lo, hi in [(0, 0.02), (0.02, 0.05), (0.05, 0.1), (0.1, 0.3), (0.3, 1.0), (1.0, np.inf)]:
        print(f"scan at {lo:.2f}-{hi:.2f} m: {100 * ((d >= lo) & (d < hi)).mean():.1f} %")
    overlap = d < 0.3
    print(f"within 0.3 m (overlap): {100 * overlap.mean():.1f} %")
    for t in (0.1, 0.15, 0.2):
        print(f"flagged at {t} m: all {100 * (d > t).mean():.1f} %, inside the overlap "
              f"{100 * (d[overlap] > t).mean():.1f} %")
    flags = overlap & (d > 0.1)
    print(f"overlap flags (0.1 m) where the reference spacing >= 5 cm: "
          f"{100 * (spacing[idx[flags]] >= 0.05).mean():.1f} %")
    e = cKDTree(scan_u).query(ref_u)[0]
    print(f"reference within 0.3 m of the scan: {100 * (e < 0.3).mean():.1f} %, flagged inside "
          f"that overlap at 0.1 m: {100 * (e[e < 0.3] > 0.1).mean():.1f} %")


if __name__ == "__main__":
    main()
