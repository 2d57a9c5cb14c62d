#!/usr/bin/python3
"""Which of gmm-sdp's components explain the points an office scan gets wrong (docs/reproduction.md,
"Splits ranked by mass"). Needs numpy and scipy and the seeds of scripts/office_kappa.sh
(OFFICE_KAPPA_DIR as there; the filter flags that scripts/gmm_path.py caches for the cost column).
Usage:
    scripts/gmm_explain.py BUILD_DIR SEED SCAN [--set k=v ...]
Runs the "new" direction of scan SCAN (1 box, 2 cylinder) as office_kappa.sh does, then prints
the kappa, the mixture's size and its lightest components (fitted points = weight x em_points),
and for the missed true points and the flagged static points the components that explain them
(gmm_office_misses.py's replay of the test: the nearest explaining component's d2): count, median
d2, weight, mean, standard deviations, and the reference points it explains best. With the cached
filter flags it also prints, for the five lightest components, the change of eq. 6's cost on the
fitted points (the reference's 2 cm voxel centroids without the filter's mixed pixels) when the
component is left out, weights renormalised, without refitting.
"""
import importlib.util
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location('misses', os.path.join(HERE, 'gmm_office_misses.py'))
m = importlib.util.module_from_spec(spec)
spec.loader.exec_module(m)
WORK = os.environ.get('OFFICE_KAPPA_DIR', '/tmp/mapdiff_office_kappa')


def model_of(path):
    lines = open(path).read().split('\n')
    value = {l.split()[0]: l.split()[1:] for l in lines if l and not l[0].isdigit() and
             not l[0] == '-' and len(l.split()) > 1}
    W, M, S = m.load_model(path)
    return W, M + np.array([float(v) for v in value['origin']]), S, int(value['em_points'][0])


def cost_without(W, M, S, X, drop):
    inv, logdet = np.linalg.inv(S), np.linalg.slogdet(S)[1]
    D = X[:, None, :] - M[None]
    L = -0.5 * (3 * np.log(2 * np.pi) + logdet) - 0.5 * np.einsum('nki,kij,nkj->nk', D, inv, D)

    def cost(keep):
        w = W[keep] / W[keep].sum()
        l = L[:, keep] + np.log(w)
        top = l.max(1)
        ll = (top + np.log(np.exp(l - top[:, None]).sum(1))).sum()
        n, k = len(X), keep.sum()
        return ll - 4.5 * np.log(n * w / 12).sum() - k / 2 * np.log(n / 12) - k * 5  # eq. 6

    full = np.ones(len(W), bool)
    out = []
    for i in drop:
        keep = full.copy()
        keep[i] = False
        out.append(cost(keep) - cost(full))
    return out


def main():
    build, seed, k, sets = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4:]
    d = os.path.join(WORK, 'seed%d' % seed)
    station = ' '.join(open(os.path.join(d, 'stations.txt')).readline().split()[1:4])
    poses = open(os.path.join(d, 'poses_true.txt')).read().splitlines()
    out, model = os.path.join(WORK, 'explain.ply'), os.path.join(WORK, 'explain.gmm')
    scan_path = os.path.join(d, 'scans', '%06d.ply' % k)
    subprocess.run([os.path.join(build, 'bin', 'mapdiff'), 'detect', '--method', 'gmm-sdp',
                    '--reference', os.path.join(d, 'reference.ply'), '--scan', scan_path,
                    '--scan-pose', ' '.join(poses[k].split()[1:8]), '--threads', '1', '--set',
                    'removed=false', '--set', 'reference_origin=' + station, *sets, '--output', out,
                    '--save-model', model], check=True, capture_output=True)
    W, M, S, n_fit = model_of(model)
    scan, o = m.read_ply(scan_path), m.read_ply(out)
    R, t = m.pose(poses[k])
    X = m.xyz(scan) @ R.T + t
    fin = np.isfinite(X).all(1)
    truth, flagged = (scan['change'] == 1) & fin, (o['change'] == 1) & fin
    pf, pt = flagged[fin].mean(), truth[fin].mean()
    pe = pf * pt + (1 - pf) * (1 - pt)
    print('seed %d scan %d: kappa %.3f, %d components, lightest %s fitted points; true %d, '
          'missed %d, false %d' % (seed, k, ((flagged == truth)[fin].mean() - pe) / (1 - pe),
                                   len(W), ' '.join('%.0f' % v for v in np.sort(W)[:4] * n_fit),
                                   truth.sum(), (truth & ~flagged).sum(), (~truth & flagged).sum()))
    ref = m.xyz(m.read_ply(os.path.join(d, 'reference.ply')))
    _, owner = m.explaining(ref, W, M, S)
    for name, sel in (('missed', truth & ~flagged), ('false', ~truth & flagged)):
        d2, c = m.explaining(X[sel], W, M, S)
        print('  %s: %d (veiled %d, no component in reach %d)' % (
            name, sel.sum(), (o['veiled'][sel] == 1).sum(), np.isinf(d2).sum()))
        ids, counts = np.unique(c[np.isfinite(d2)], return_counts=True)
        for i in ids[np.argsort(-counts)][:4]:
            mine = np.isfinite(d2) & (c == i)
            print('    component %d: %d points, d2 median %.1f; weight %.5f (%.0f fitted points), '
                  'mean (%.2f %.2f %.2f), sd (%.3f %.3f %.3f), explains %d reference points' % (
                      i, mine.sum(), np.median(d2[mine]), W[i], W[i] * n_fit, *M[i],
                      *np.sqrt(np.diag(S[i])), (owner == i).sum()))
    flags = os.path.join(WORK, 'perturb', 'veiled_%d.npy' % seed)
    if os.path.exists(flags):
        P = ref[np.isfinite(ref).all(1) & ~np.load(flags)]
        _, inverse, count = np.unique(np.floor(P / 0.02).astype(np.int64), axis=0,
                                      return_inverse=True, return_counts=True)
        C = np.zeros((len(count), 3))
        np.add.at(C, inverse.ravel(), P)
        C /= count[:, None]
        light = np.argsort(W)[:5]
        print('  eq. 6 without each of the five lightest (fitted points %d): %s' % (len(C), ', '.join(
            'component %d (%.0f points) %+.1f' % (i, W[i] * n_fit, dc)
            for i, dc in zip(light, cost_without(W, M, S, C, light)))))


if __name__ == '__main__':
    main()
