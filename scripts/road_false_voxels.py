#!/usr/bin/python3
"""Where are a sequence's false changed voxels? Depth from the camera and kind of surface.

usage: scripts/road_false_voxels.py SIM_FOLDER SEQUENCE_FOLDER [VOXEL_M]

SIM_FOLDER: `mapdiff simulate --scenario road` output (poses_true.txt; the scans' object_id is
the truth). SEQUENCE_FOLDER: `mapdiff sequence` output over those scans (scans/NNNNNN.ply with
the method's `change` flag). Voxels are keyed as `mapdiff bench` keys them: floor(true_pose * p /
VOXEL_M), 0.4 m by default. A flagged voxel is false when no scan point of an object lies in it;
its depth is the smallest camera depth (optical z) at which it was flagged. The surface kind is
from the road scene's layout (facades at y < 0.3 m or y > 9.7 m, ground below z = 0.35 m).
Needs numpy (Debian python3-numpy).
"""
import collections
import sys

import numpy as np


def read_ply(path):
    with open(path, 'rb') as f:
        header = b''
        while not header.endswith(b'end_header\n'):
            line = f.readline()
            if not line:
                sys.exit(f'{path}: no end_header')
            header += line
        lines = header.decode().splitlines()
        types = {'float': 'f4', 'int': 'i4', 'uchar': 'u1'}
        props = [l.split()[1:] for l in lines if l.startswith('property')]
        n = int(next(l for l in lines if l.startswith('element vertex')).split()[2])
        dt = np.dtype([(p[1], '<' + types[p[0]]) for p in props])
        return np.frombuffer(f.read(n * dt.itemsize), dt, n)


def rotation(qx, qy, qz, qw):
    return np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                     [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                     [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])


def surface(w):
    x, y, z = w
    if y < 0.3 or y > 9.7:
        return 'facade'
    if z < 0.35:
        return 'road, sidewalk, kerb'
    return 'other (car, trees, posts)'


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    sim, seq = sys.argv[1], sys.argv[2]
    s = float(sys.argv[3]) if len(sys.argv) > 3 else 0.4
    poses = [list(map(float, l.split())) for l in open(f'{sim}/poses_true.txt')
             if l.strip() and not l.startswith('#')]
    flagged = {}  # voxel -> (smallest depth flagged at, world point)
    truth = set()
    bins = np.arange(0, 18, 2.0)
    points = np.zeros(len(bins) - 1)
    false_points = np.zeros(len(bins) - 1)
    for i, p in enumerate(poses):
        a = read_ply(f'{seq}/scans/{i:06d}.ply')
        ok = np.isfinite(a['x'])
        local = np.stack([a['x'], a['y'], a['z']], 1)[ok].astype(np.float64)
        world = local @ rotation(*p[4:8]).T + np.array(p[1:4])
        keys = np.floor(world / s).astype(np.int64)
        depth = local[:, 2]
        oid = a['object_id'][ok]
        changed = a['change'][ok] > 0
        truth.update(map(tuple, keys[oid > 0]))
        points += np.histogram(depth, bins)[0]
        false_points += np.histogram(depth[changed & (oid == 0)], bins)[0]
        for k, d, w in zip(map(tuple, keys[changed]), depth[changed], world[changed]):
            if k not in flagged or d < flagged[k][0]:
                flagged[k] = (d, w)
    false = {k: v for k, v in flagged.items() if k not in truth}
    print(f'voxels flagged {len(flagged)}, holding an object point {len(flagged) - len(false)}, '
          f'false {len(false)}')
    print('false voxels by surface:', dict(collections.Counter(surface(v[1]) for v in false.values())))
    per_bin = np.histogram([v[0] for v in false.values()], bins)[0]
    print('| depth m | scan points | flagged, not on an object | false voxels (nearest depth) |')
    print('|---|---:|---:|---:|')
    for b0, b1, n, f, v in zip(bins[:-1], bins[1:], points, false_points, per_bin):
        print(f'| {b0:.0f}-{b1:.0f} | {int(n)} | {int(f)} ({f / max(n, 1):.1%}) | {v} |')


if __name__ == '__main__':
    main()
