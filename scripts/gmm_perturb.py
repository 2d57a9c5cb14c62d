#!/usr/bin/python3
"""How much of a gmm-sdp result is the greedy split-EM path (docs/reproduction.md, "veil_grow,
traced"). Needs numpy and scipy and, for the office, the seeds (and reference_local.ply) that
scripts/office_kappa.sh writes; OFFICE_KAPPA_DIR and OFFICE_KAPPA_SEEDS as there. Usage:
    scripts/gmm_perturb.py office BUILD_DIR N DRAWS [--set k=v ...]
    scripts/gmm_perturb.py velodyne BUILD_DIR N DRAWS [--set k=v ...]
    scripts/gmm_perturb.py trace BUILD_DIR SEED SCAN [--set k=v ...]
    scripts/gmm_perturb.py rules BUILD_DIR

office: per seed and draw, N random reference points that the veil filter did not flag are left
  out of the file (numpy default_rng(100 + draw)), and the "new" direction of the box and
  cylinder scans is run as office_kappa.sh does: kappa and the mixture's components. N = 0 gives
  the defaults' figures.
velodyne: the same with N random scan points of the real static street (fast_gicp-velodyne,
  default_rng(200 + draw)), both directions: new and gone counts, and how many of the gone are
  the reference's no-return points (x = y = z = 0).
trace: the "new" run of SEED's scan SCAN with the defaults and with the --set options given
  (veil_grow=true when none): components, false alarms each has that the other has not, their
  distance to the reference, the grown veil near them, and the default components that
  explained them (weight, mean, sd; their reference points: all, the filter's, the grown veil's,
  the simulator's `edge`).
rules: per office reference (and the Velodyne scan), how many points each way of growing the
  veil adds, and how many of those carry the simulator's `edge` flag (real mixed pixels): 8 nearest
  points (grown_veil), 8 nearest rays within 1 deg (the filter's own neighbours), and 8 nearest
  points whose lines to their veiled neighbours run within veil_angle_deg of the ray.
"""
import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
from scipy.spatial import cKDTree

HERE = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location('misses', os.path.join(HERE, 'gmm_office_misses.py'))
misses = importlib.util.module_from_spec(spec)
spec.loader.exec_module(misses)
WORK = os.environ.get('OFFICE_KAPPA_DIR', '/tmp/mapdiff_office_kappa')
SEEDS = [int(s) for s in os.environ.get('OFFICE_KAPPA_SEEDS', '1 2 3').split()]
REAL = os.path.join(HERE, '..', '..', 'shared', 'data', 'real', 'fast_gicp-velodyne')
TMP = os.path.join(WORK, 'perturb')
PLY_TYPES = {'<f4': 'float', '<f8': 'double', '<i4': 'int', '<u4': 'uint', '|u1': 'uchar'}


def detect(mapdiff, args):
    subprocess.run([mapdiff, 'detect', '--method', 'gmm-sdp', '--threads', '1', *args], check=True,
                   capture_output=True)


def write_ply(path, cloud):
    names = cloud.dtype.names
    head = ('ply\nformat binary_little_endian 1.0\nelement vertex %d\n' % len(cloud) +
            ''.join('property %s %s\n' % (PLY_TYPES[cloud.dtype[n].str], n) for n in names) +
            'end_header\n')
    with open(path, 'wb') as f:
        f.write(head.encode() + np.ascontiguousarray(cloud).tobytes())


def seed_files(seed):
    d = os.path.join(WORK, 'seed%d' % seed)
    station = open(os.path.join(d, 'stations.txt')).readline().split()[1:8]
    poses = [' '.join(l.split()[1:8]) for l in open(os.path.join(d, 'poses_true.txt'))]
    return d, station, poses


def filter_flags(mapdiff, seed):
    """The veil filter's verdict on the reference: the reference as a scan from its station,
    every point flagged (threshold ~0, one component), so `veiled` is the filter's flag."""
    d, station, _ = seed_files(seed)
    out = os.path.join(TMP, 'veiled.ply')
    detect(mapdiff, ['--reference', os.path.join(d, 'reference.ply'), '--scan',
                     os.path.join(d, 'reference_local.ply'), '--scan-pose', ' '.join(station),
                     '--set', 'removed=false', '--set', 'threshold=0.0000001', '--set',
                     'veil_surface=false', '--set', 'field_of_view=false', '--set',
                     'max_components=1', '--output', out])
    return misses.read_ply(out)['veiled'] == 1


def new_run(mapdiff, seed, k, reference, sets, tag):
    d, station, poses = seed_files(seed)
    out, model = os.path.join(TMP, tag + '.ply'), os.path.join(TMP, tag + '.gmm')
    detect(mapdiff, ['--reference', reference, '--scan', os.path.join(d, 'scans', '%06d.ply' % k),
                     '--scan-pose', poses[k], '--set', 'removed=false', '--set',
                     'reference_origin=' + ' '.join(station[:3]), *sets, '--output', out,
                     '--save-model', model])
    r = json.loads(subprocess.run([mapdiff, 'eval', '--prediction', out, '--truth',
                                   os.path.join(d, 'scans', '%06d.ply' % k)], check=True,
                                  capture_output=True).stdout)
    return r['kappa'], misses.read_ply(out), misses.load_model(model)


def office(mapdiff, n, draws, sets):
    print('| seed | draw | box kappa | cylinder kappa | components |')
    print('|---|---|---|---|---|')
    for seed in SEEDS:
        d, _, _ = seed_files(seed)
        ref = misses.read_ply(os.path.join(d, 'reference.ply'))
        outside = np.flatnonzero(~filter_flags(mapdiff, seed))
        for draw in range(draws):
            keep = np.ones(len(ref), bool)
            if n:
                keep[np.random.default_rng(100 + draw).choice(outside, n, replace=False)] = False
            path = os.path.join(TMP, 'reference.ply')
            write_ply(path, ref[keep])
            kb, _, model = new_run(mapdiff, seed, 1, path, sets, 'box')
            kc, _, _ = new_run(mapdiff, seed, 2, path, sets, 'cylinder')
            print('| %d | %d | %.3f | %.3f | %d |' % (seed, draw, kb, kc, len(model[0])), flush=True)


def velodyne(mapdiff, n, draws, sets):
    ref, scan, pose = (os.path.join(REAL, f) for f in ('251370668.pcd', '251371071.pcd',
                                                       'relative.txt'))
    flags = os.path.join(TMP, 'velodyne_veiled.ply')
    detect(mapdiff, ['--reference', ref, '--scan', scan, '--scan-pose', pose, '--set',
                     'removed=false', '--set', 'threshold=0.0000001', '--set', 'veil_surface=false',
                     '--set', 'field_of_view=false', '--set', 'max_components=1', '--output', flags])
    cloud = misses.read_ply(flags)
    xyz = misses.xyz(cloud)
    outside = np.flatnonzero((cloud['veiled'] == 0) & np.isfinite(xyz).all(1) &
                             (np.abs(xyz).sum(1) > 0))
    print('| draw | new | gone | gone at 0 0 0 |')
    print('|---|---|---|---|')
    for draw in range(draws):
        keep = np.ones(len(cloud), bool)
        if n:
            keep[np.random.default_rng(200 + draw).choice(outside, n, replace=False)] = False
        kept = np.zeros(keep.sum(), dtype=[('x', '<f4'), ('y', '<f4'), ('z', '<f4')])
        for c in 'xyz':
            kept[c] = cloud[c][keep]
        path = os.path.join(TMP, 'velodyne_scan.ply')
        write_ply(path, kept)
        report, removed = os.path.join(TMP, 'velodyne.json'), os.path.join(TMP, 'gone.ply')
        detect(mapdiff, ['--reference', ref, '--scan', path, '--scan-pose', pose, *sets,
                         '--output', os.path.join(TMP, 'velodyne_new.ply'), '--removed', removed,
                         '--report', report])
        r, g = json.load(open(report)), misses.read_ply(removed)
        zero = (g['change'] == 1) & (np.abs(misses.xyz(g)).sum(1) == 0)
        print('| %d | %d | %d | %d |' % (draw, r['scan_changed'], r['reference_changed'],
                                         zero.sum()), flush=True)


def grown_by_points(points, veiled):
    """core/veil.hpp's grown_veil (without the filter's own): more than half of the 8 nearest
    finite points veiled."""
    fin = np.flatnonzero(np.isfinite(points).all(1))
    _, nn = cKDTree(points[fin]).query(points[fin], 9)
    out = np.zeros(len(points), bool)
    out[fin] = veiled[fin[nn[:, 1:]]].sum(1) > 4
    return out & ~veiled


def trace(mapdiff, seed, k, sets):
    d, _, poses = seed_files(seed)
    refc = misses.read_ply(os.path.join(d, 'reference.ply'))
    ref = misses.xyz(refc)
    veiled = filter_flags(mapdiff, seed)
    grown = grown_by_points(ref, veiled)
    edge = refc['edge'] == 1
    path = os.path.join(d, 'reference.ply')
    ka, a, (Wa, Ma, Sa) = new_run(mapdiff, seed, k, path, [], 'a')
    kb, b, (Wb, Mb, Sb) = new_run(mapdiff, seed, k, path, sets, 'b')
    scan = misses.read_ply(os.path.join(d, 'scans', '%06d.ply' % k))
    R, t = misses.pose('0 ' + poses[k])
    X = misses.xyz(scan) @ R.T + t
    fin = np.isfinite(X).all(1)
    truth = (scan['change'] == 1) & fin
    fa, fb = (a['change'] == 1) & fin & ~truth, (b['change'] == 1) & fin & ~truth
    print('seed %d scan %d: filter %d reference points, grown veil adds %d (%d edge)' % (
        seed, k, veiled.sum(), grown.sum(), (grown & edge).sum()))
    print('kappa %.3f / %.3f; components %d / %d; false alarms %d / %d; true found %d / %d' % (
        ka, kb, len(Wa), len(Wb), fa.sum(), fb.sum(), ((a['change'] == 1) & truth).sum(),
        ((b['change'] == 1) & truth).sum()))
    extra = fb & ~fa
    E = X[extra]
    rfin = np.isfinite(ref).all(1)
    dist = cKDTree(ref[rfin]).query(E)[0]
    near_grown = np.array([len(x) for x in cKDTree(ref[grown]).query_ball_point(E, 0.1)])
    print('%d false alarms only with the option (%d only without): %d over 5 cm from every '
          'reference point, %d edge; %d have no grown point within 10 cm; median (%s)' % (
              extra.sum(), (fa & ~fb).sum(), (dist > 0.05).sum(), (scan['edge'][extra] == 1).sum(),
              (near_grown == 0).sum(), ', '.join('%.2f' % v for v in np.median(E, 0))))
    da, ca = misses.explaining(E, Wa, Ma, Sa)
    db, _ = misses.explaining(E, Wb, Mb, Sb)
    print('d2 of their explaining component: median %.1f without the option, %.1f with (%d none '
          'in reach)' % (np.median(da), np.median(db[np.isfinite(db)]), np.isinf(db).sum()))
    own = np.empty(len(ref), int)
    inv, logdet = np.linalg.inv(Sa), np.linalg.slogdet(Sa)[1]
    for s in range(0, len(ref), 5000):
        D = ref[s:s + 5000, None, :] - Ma[None]
        own[s:s + 5000] = (np.log(Wa) - 0.5 * logdet -
                           0.5 * np.einsum('nki,kij,nkj->nk', D, inv, D)).argmax(1)
    for c, n in sorted(zip(*np.unique(ca, return_counts=True)), key=lambda v: -v[1]):
        mine = own == c
        print('  component %2d explained %3d of them: weight %.5f, mean %s, sd %s m; reference '
              'points %d: filter %d, grown %d, edge %d' % (
                  c, n, Wa[c], np.round(Ma[c], 2), np.round(np.sqrt(np.linalg.eigvalsh(Sa[c])), 3),
                  mine.sum(), (mine & veiled).sum(), (mine & grown).sum(), (mine & edge).sum()))


def rules(mapdiff):
    cos_min = np.cos(np.radians(20))
    chord = 2 * np.sin(np.radians(0.5))

    def count(points, veiled, sensor, edge):
        fin = np.flatnonzero(np.isfinite(points).all(1) &
                             (np.linalg.norm(points - sensor, axis=1) > 1e-3))
        P, v = points[fin], veiled[fin]
        _, nn = cKDTree(P).query(P, 9)
        nn = nn[:, 1:]
        nv = v[nn]
        r = np.linalg.norm(P - sensor, axis=1)
        u = (P - sensor) / r[:, None]
        seg = P[nn] - P[:, None, :]
        ray = np.where((r[:, None] <= r[nn])[..., None], u[:, None, :], u[nn])
        lined = (np.abs(np.einsum('nkj,nkj->nk', ray, seg)) >
                 cos_min * np.maximum(np.linalg.norm(seg, axis=2), 1e-9))
        da, na = cKDTree(u).query(u, 9, distance_upper_bound=chord)
        ok = np.isfinite(da[:, 1:])
        near_rays = v[np.where(ok, na[:, 1:], 0)] & ok
        grown = {'8 nearest points': nv.sum(1) > 4,
                 '8 nearest rays': 2 * near_rays.sum(1) > ok.sum(1),
                 'lined up along the ray': (nv & lined).sum(1) > 4}
        cells = []
        for g in grown.values():
            g = g & ~v
            cells.append('%d' % g.sum() + (' (%d edge)' % (g & edge[fin]).sum() if edge is not None
                                           else ''))
        return grown.keys(), cells

    for seed in SEEDS:
        d, station, _ = seed_files(seed)
        refc = misses.read_ply(os.path.join(d, 'reference.ply'))
        v = filter_flags(mapdiff, seed)
        names, cells = count(misses.xyz(refc), v, np.array([float(x) for x in station[:3]]),
                             refc['edge'] == 1)
        if seed == SEEDS[0]:
            print('| cloud | filter | ' + ' | '.join(names) + ' |')
            print('|---|---|' + '---|' * len(cells))
        print('| office seed %d reference | %d | %s |' % (seed, v.sum(), ' | '.join(cells)))
    flags = os.path.join(TMP, 'velodyne_veiled.ply')
    detect(mapdiff, ['--reference', os.path.join(REAL, '251370668.pcd'), '--scan',
                     os.path.join(REAL, '251371071.pcd'), '--scan-pose',
                     os.path.join(REAL, 'relative.txt'), '--set', 'removed=false', '--set',
                     'threshold=0.0000001', '--set', 'veil_surface=false', '--set',
                     'field_of_view=false', '--set', 'max_components=1', '--output', flags])
    c = misses.read_ply(flags)
    _, cells = count(misses.xyz(c), c['veiled'] == 1, np.zeros(3), None)
    print('| Velodyne scan 251371071 | %d | %s |' % ((c['veiled'] == 1).sum(), ' | '.join(cells)))


def main():
    what, mapdiff = sys.argv[1], os.path.join(sys.argv[2], 'bin', 'mapdiff')
    rest = sys.argv[3:]
    sets = [a for i, a in enumerate(rest) if a == '--set' or (i and rest[i - 1] == '--set')]
    args = [a for a in rest if a not in sets]
    os.makedirs(TMP, exist_ok=True)
    if what == 'office':
        office(mapdiff, int(args[0]), int(args[1]), sets)
    elif what == 'velodyne':
        velodyne(mapdiff, int(args[0]), int(args[1]), sets)
    elif what == 'trace':
        trace(mapdiff, int(args[0]), int(args[1]), sets or ['--set', 'veil_grow=true'])
    elif what == 'rules':
        rules(mapdiff)
    else:
        sys.exit('gmm_perturb.py: unknown command %s (office, velodyne, trace, rules)' % what)


if __name__ == '__main__':
    main()
