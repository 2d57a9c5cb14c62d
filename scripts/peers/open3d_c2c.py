#!/usr/bin/python3
"""Open3D's compute_point_cloud_distance as the peer of `mapdiff detect --method c2c`.

usage: /usr/bin/python3 open3d_c2c.py REFERENCE.ply SCAN.ply OUT_DISTANCES.npy

Prints one JSON line with the load time and the time of the distance call alone (which builds
Open3D's kd-tree of the reference and finds the exact nearest distance of every scan point).
The distances go to OUT_DISTANCES.npy (float64, one per scan point, in file order).
"""
import json
import sys
import time

import numpy as np
import open3d as o3d


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    reference_path, scan_path, out_path = sys.argv[1:]
    start = time.perf_counter()
    reference = o3d.io.read_point_cloud(reference_path)
    scan = o3d.io.read_point_cloud(scan_path)
    load_ms = (time.perf_counter() - start) * 1e3

    start = time.perf_counter()
    distances = scan.compute_point_cloud_distance(reference)
    distance_ms = (time.perf_counter() - start) * 1e3

    distances = np.asarray(distances)
    np.save(out_path, distances)
    print(json.dumps({"load_ms": load_ms, "distance_ms": distance_ms,
                      "reference_points": len(reference.points),
                      "scan_points": len(scan.points)}))


if __name__ == "__main__":
    main()
