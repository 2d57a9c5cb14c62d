#!/usr/bin/python3
"""Where are a sequence's false changed voxels, and what made them?

usage: scripts/road_false_voxels.py SIM_FOLDER SEQUENCE_FOLDER [VOXEL_M] [--key used|true]
                                    [--explain [--range-sigma K]] [--list N]

SIM_FOLDER: `mapdiff simulate --scenario road` output (reference.ply, poses.txt, poses_true.txt;
the scans' object_id is the truth, their `edge` flag marks fattened pixels). SEQUENCE_FOLDER:
`mapdiff sequence` output over those scans (scans/NNNNNN.ply with the method's `change` flag;
summary.json's `pose_used` where it ran with --align).

Voxels (VOXEL_M, 0.4 m by default) are keyed floor(pose * p / VOXEL_M) with, by default
(--key used), the pose the method detected the scan in: poses.txt, or `pose_used` after --align.
That is how `mapdiff bench` keys them (the scan in its estimated pose, where the method saw it),
and for ndt-class it is the method's own voxel, so a flagged voxel is one the method flagged.
--key true keys them by the true pose (poses_true.txt) instead, as this script did before: the
points of one flagged method voxel then spread over two or more keys, so it counts more voxels
than bench (seed 1, uncapped: 5503 against bench's 4822).

A flagged voxel is false when no scan point of an object lies in it (in the same keys); an
object counts as found when a flagged point carries its object_id (bench's test instead asks for
a flagged point within 5 cm of the box, by the true pose). A false voxel's depth
is the smallest camera depth (optical z) at which it was flagged. The surface kind is from the
road scene's layout (facades at y < 0.3 m or y > 9.7 m, ground below z = 0.35 m, kerbs within
0.3 m of y = 2 m or y = 8 m).

--explain (ndt-class at its defaults, --key used only): for every false voxel, at the frame that
flagged it nearest, the scan cell of its points and the map's overlapped cells are rebuilt here
as ndt-class builds them (ndt_class.hpp: classes from the eigenvalues, the sheet, line,
partial-view, containment and thick-sheet tests; --range-sigma K as range_sigma_per_m2=K, the
sensor at the pose's position), and the voxel's points are tested again twice: placed by the
true pose instead of the estimated one (same points, so a match there means the localisation
error made the flag), and without their edge-fattened pixels. --list N prints the N nearest.
Needs numpy (Debian python3-numpy).
"""
import collections
import json
import os
import sys

import numpy as np

# ndt-class defaults (src/mapdiff/methods/ndt_class.hpp)
MIN_POINTS, LINE_RATIO, SHEET_RATIO = 6, 0.1, 0.1
NT = VT = 0.5
SHEET_TOLERANCE, SHEET_THICKNESS = 0.02, 0.02
CLASSES = ('empty', 'sphere', 'sheet', 'line')


from plyio import read_ply  # noqa: E402  (scripts/plyio.py)


def rotation(qx, qy, qz, qw):
    return np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                     [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                     [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])


def read_poses(path):
    """Per line 'stamp x y z qx qy qz qw': (R, t) per scan."""
    out = []
    for l in open(path):
        if l.strip() and not l.startswith('#'):
            v = list(map(float, l.split()))
            out.append((rotation(*v[4:8]), np.array(v[1:4])))
    return out


def used_poses(sim, seq):
    poses = read_poses(f'{sim}/poses.txt')
    path = f'{seq}/summary.json'
    if os.path.exists(path):
        scans = json.load(open(path)).get('scans', [])
        for i, s in enumerate(scans):
            p = s.get('pose_used')
            if p is not None:
                poses[i] = (rotation(*p[3:7]), np.array(p[0:3]))
    return poses


def surface(w):
    x, y, z = w
    if y < 0.3 or y > 9.7:
        return 'facade'
    if z < 0.35:
        return 'kerb' if min(abs(y - 2.0), abs(y - 8.0)) < 0.3 else 'road, sidewalk'
    return 'other (car, trees, posts)'


# ---- ndt-class, rebuilt (ndt_class.cpp) ----

class Cell:
    def __init__(self, pts):
        self.n = len(pts)
        if self.n >= 2:
            self.cov = np.cov(pts.T)
            self.l, self.v = np.linalg.eigh(self.cov)  # ascending
        self.shape = self.classify()

    def classify(self):
        if self.n < MIN_POINTS:
            return 0
        l = self.l
        if l[1] < LINE_RATIO * l[2]:
            return 3
        if l[0] < SHEET_RATIO * l[1]:
            return 2
        return 1

    def spread_along(self, n, noise=None):
        proj = self.v.T @ n
        along = 0.0 if noise is None else float(noise @ n)
        return float(np.sqrt(max(0.0, self.l @ (proj * proj) - along * along)))

    def thickness(self):
        return float(np.sqrt(max(0.0, self.l[0])))


def contained_in(a, b, tol, noise):
    excess = a.cov - (0 if noise is None else np.outer(noise, noise)) - b.cov
    for u in np.linalg.eigh(excess)[1].T:
        if a.spread_along(u, noise) > b.spread_along(u) + tol:
            return False
    return True


def dissimilarity(a, b, noise=None):
    """(score, reason) of scan cell a against map cell b, as ndt_class::dissimilarity; noise:
    the scan cell's range-noise vector sigma(r) d (range_sigma_per_m2), or None."""
    sa, sb = a.shape, b.shape
    if sa != sb and sa != 0 and sb != 0:
        if (a.spread_along(b.v[:, 0], noise) <= SHEET_TOLERANCE if sb == 2
                else contained_in(a, b, SHEET_TOLERANCE, noise)):
            return 0.0, 'partial view'
    if sa != sb:
        return 1.0, 'class'
    if sa == 2 and a.spread_along(b.v[:, 0], noise) > b.thickness() + SHEET_THICKNESS:
        return 1.0, 'thick sheet'
    if sa in (2, 3):
        col = 0 if sa == 2 else 2
        c = abs(float(a.v[:, col] @ b.v[:, col]))
        return (0.0, 'match') if c >= (NT if sa == 2 else VT) else (1.0 - c, 'angle')
    return 0.0, 'match'


class MapCells:
    """The reference's cells on the eight half-voxel-offset grids, built on demand."""

    def __init__(self, ref, s):
        self.ref, self.s = ref, s
        self.cells = {}

    def prepare(self, half_keys):
        want = set(half_keys)
        for g in range(8):
            o = np.array([g & 1, (g >> 1) & 1, (g >> 2) & 1])
            mine = {h for h in want if all((h[i] - 1 - o[i]) % 2 == 0 for i in range(3))}
            if not mine:
                continue
            k = np.floor((self.ref - o * self.s / 2) / self.s).astype(np.int64)
            h = 2 * k + 1 + o
            lin = (h[:, 0] * 1000003 + h[:, 1]) * 1000003 + h[:, 2]
            wl = np.array([(a * 1000003 + b) * 1000003 + c for a, b, c in mine], dtype=np.int64)
            sel = np.isin(lin, wl)
            order = np.argsort(lin[sel], kind='stable')
            pts, ls = self.ref[sel][order], lin[sel][order]
            hs = h[sel][order]
            bounds = np.flatnonzero(np.diff(ls)) + 1
            for chunk, hk in zip(np.split(pts, bounds), np.split(hs, bounds)):
                if len(chunk):
                    self.cells[tuple(hk[0])] = Cell(chunk)

    def get(self, h):
        return self.cells.get(h)


EMPTY = Cell(np.zeros((0, 3)))


def best_match(map_cells, cell, base, noise=None):
    """Least dissimilarity over the 27 map cells around base-grid voxel `base`, with its
    reason."""
    best = (1.0, 'class')
    centre = tuple(2 * np.array(base) + 1)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                m = map_cells.get((centre[0] + dx, centre[1] + dy, centre[2] + dz)) or EMPTY
                d = dissimilarity(cell, m, noise)
                if d[0] < best[0]:
                    best = d
    return best


def neighbours27(base):
    c = 2 * np.array(base) + 1
    return [(c[0] + dx, c[1] + dy, c[2] + dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1)
            for dz in (-1, 0, 1)]


def load_scan(seq, i):
    a = read_ply(f'{seq}/scans/{i:06d}.ply')
    ok = np.isfinite(a['x'])
    local = np.stack([a['x'], a['y'], a['z']], 1)[ok].astype(np.float64)
    edge = a['edge'][ok] if 'edge' in a.dtype.names else np.zeros(len(local), np.uint8)
    return local, a['object_id'][ok], a['change'][ok] > 0, edge


def noise_of(pts, sensor, k):
    if k <= 0 or len(pts) == 0:
        return None
    ray = pts.mean(0) - sensor
    return k * np.linalg.norm(ray) * ray


def explain(sim, seq, s, false, used, true, listing, k_noise):
    r = read_ply(f'{sim}/reference.ply')
    ref = np.stack([r['x'], r['y'], r['z']], 1).astype(np.float64)
    ref = ref[np.isfinite(ref).all(1)]
    cells = MapCells(ref, s)
    cells.prepare([h for k in false for h in neighbours27(k)])
    by_frame = collections.defaultdict(list)
    for k, v in false.items():
        by_frame[v[2]].append(k)
    rows = []
    for i, keys in sorted(by_frame.items()):
        local, _, _, edge = load_scan(seq, i)
        R, t = used[i]
        world = local @ R.T + t
        kk = np.floor(world / s).astype(np.int64)
        Rt, tt = true[i]
        world_true = local @ Rt.T + tt
        for k in keys:
            sel = (kk == np.array(k)).all(1)
            pts = world[sel]
            cell = Cell(pts)
            centre = cells.get(tuple(2 * np.array(k) + 1)) or EMPTY
            score, why = best_match(cells, cell, k, noise_of(pts, t, k_noise))
            # The same points where the true pose puts them, judged in the voxel holding most.
            pt = world_true[sel]
            kt = tuple(np.floor(pt.mean(0) / s).astype(np.int64))
            cells.prepare([h for h in neighbours27(kt) if cells.get(h) is None])
            t_score, _ = best_match(cells, Cell(pt), kt, noise_of(pt, tt, k_noise))
            ne = pts[edge[sel] == 0]
            e_score = (best_match(cells, Cell(ne), k, noise_of(ne, t, k_noise))[0]
                       if len(ne) < len(pts) else score)
            rows.append(dict(key=k, frame=i, depth=false[k][0], surface=surface(false[k][1]),
                             n=len(pts), edge=int(edge[sel].sum()), scan=CLASSES[cell.shape],
                             map=CLASSES[centre.shape], why=why, score=score,
                             true_pose_matches=t_score == 0.0,
                             no_edge_matches=e_score == 0.0))
    print(f'\n{len(rows)} false voxels, each at the frame that flagged it nearest:')
    print('scan class vs map class (map voxel at the same place):',
          dict(collections.Counter(f"{x['scan']}/{x['map']}" for x in rows).most_common()))
    print('why unmatched (over the 27 map voxels):',
          dict(collections.Counter(x['why'] for x in rows)))
    n_true = sum(x['true_pose_matches'] for x in rows)
    n_edge = sum(x['edge'] > 0 for x in rows)
    n_edge_fix = sum(x['no_edge_matches'] for x in rows)
    print(f'matched when its points are placed by the true pose: {n_true}')
    print(f'holding edge-fattened points: {n_edge}; matched without them: {n_edge_fix}')
    print('| surface | false voxels | within 4 m | true pose matches | holds fattened points |')
    print('|---|---:|---:|---:|---:|')
    for kind in sorted({x['surface'] for x in rows}):
        xs = [x for x in rows if x['surface'] == kind]
        print(f"| {kind} | {len(xs)} | {sum(x['depth'] < 4 for x in xs)} | "
              f"{sum(x['true_pose_matches'] for x in xs)} | {sum(x['edge'] > 0 for x in xs)} |")
    for x in sorted(rows, key=lambda x: x['depth'])[:listing]:
        print(x)


def main():
    args = [a for a in sys.argv[1:]]
    key_by, do_explain, listing, k_noise = 'used', False, 0, 0.0
    if '--range-sigma' in args:
        j = args.index('--range-sigma')
        k_noise = float(args[j + 1])
        del args[j:j + 2]
    if '--key' in args:
        j = args.index('--key')
        key_by = args[j + 1]
        del args[j:j + 2]
    if '--list' in args:
        j = args.index('--list')
        listing = int(args[j + 1])
        del args[j:j + 2]
    if '--explain' in args:
        args.remove('--explain')
        do_explain = True
    if len(args) < 2 or key_by not in ('used', 'true'):
        sys.exit(__doc__)
    sim, seq = args[0], args[1]
    s = float(args[2]) if len(args) > 2 else 0.4
    true = read_poses(f'{sim}/poses_true.txt')
    used = used_poses(sim, seq)
    poses = used if key_by == 'used' else true
    flagged = {}  # voxel -> (smallest depth flagged at, world point, frame)
    truth = set()
    objects, found = set(), set()  # object ids seen; those with a flagged point
    bins = np.arange(0, 18, 2.0)
    points = np.zeros(len(bins) - 1)
    false_points = np.zeros(len(bins) - 1)
    for i, (R, t) in enumerate(poses):
        local, oid, changed, _ = load_scan(seq, i)
        world = local @ R.T + t
        keys = np.floor(world / s).astype(np.int64)
        depth = local[:, 2]
        truth.update(map(tuple, keys[oid > 0]))
        objects.update(np.unique(oid[oid > 0]).tolist())
        found.update(np.unique(oid[(oid > 0) & changed]).tolist())
        points += np.histogram(depth, bins)[0]
        false_points += np.histogram(depth[changed & (oid == 0)], bins)[0]
        for k, d, w in zip(map(tuple, keys[changed]), depth[changed], world[changed]):
            if k not in flagged or d < flagged[k][0]:
                flagged[k] = (d, w, i)
    false = {k: v for k, v in flagged.items() if k not in truth}
    print(f'keyed by the {key_by} pose: voxels flagged {len(flagged)}, holding an object point '
          f'{len(flagged) - len(false)}, false {len(false)}; objects with a flagged point '
          f'{len(found)} of {len(objects)}')
    print('false voxels by surface:', dict(collections.Counter(surface(v[1]) for v in false.values())))
    per_bin = np.histogram([v[0] for v in false.values()], bins)[0]
    print('| depth m | scan points | flagged, not on an object | false voxels (nearest depth) |')
    print('|---|---:|---:|---:|')
    for b0, b1, n, f, v in zip(bins[:-1], bins[1:], points, false_points, per_bin):
        print(f'| {b0:.0f}-{b1:.0f} | {int(n)} | {int(f)} ({f / max(n, 1):.1%}) | {v} |')
    if do_explain:
        if key_by != 'used':
            sys.exit('--explain needs --key used (the method\'s own voxels)')
        explain(sim, seq, s, false, used, true, listing, k_noise)


if __name__ == '__main__':
    main()
