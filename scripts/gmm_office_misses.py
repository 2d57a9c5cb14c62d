#!/usr/bin/python3
"""Which office box / cylinder points gmm-sdp misses and which static points it flags, and why
(docs/reproduction.md, "Why the box is missed"). Needs numpy and scipy (Debian python3-numpy,
python3-scipy) and the seeds that scripts/office_kappa.sh simulates. Usage:
    [OFFICE_KAPPA_SEEDS="1 2 3"] scripts/gmm_office_misses.py BUILD_DIR [OFFICE_KAPPA_DIR] [--set k=v ...]

For each seed (default 1-3) it runs `mapdiff detect` on the box (scan 1) and cylinder (scan 2) scans as
office_kappa.sh's "new" direction does, saves the model, and replays the model's test in numpy
(the component that explains a point: posterior above 1 - explain_probability, else the most
probable; chi-square 0.999; the reach of gmm_detect.hpp) to say, per point:
  missed (true, not flagged): veiled (the scan's veil filter unflagged it), floor (explained by a
    floor component, point under 5 cm), light (explained by a component of weight < 0.005),
    other;
  unseen: static points the field-of-view rule unflagged (outside the reference's view);
  flagged static: mixed (the simulator's `edge`), floor (under 5 cm), no component within reach,
    far (over 5 cm from every reference point), other.
"""
import os
import subprocess
import sys

import numpy as np
from scipy.spatial import cKDTree
from scipy.stats import chi2

from plyio import read_ply  # noqa: E402  (scripts/plyio.py)


def xyz(c):
    return np.stack([c['x'], c['y'], c['z']], 1).astype(float)


def pose(line):
    v = [float(x) for x in line.split()]
    t, (qx, qy, qz, qw) = np.array(v[1:4]), v[4:8]
    R = np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                  [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                  [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])
    return R, t


def load_model(path):
    lines = open(path).read().split('\n')
    at = next(i for i, l in enumerate(lines) if l.startswith('components'))
    k = int(lines[at].split()[1])
    W, M, S = [], [], []
    for l in lines[at + 1:at + 1 + k]:
        v = [float(x) for x in l.split()]
        a, b, c, d, e, f = v[4:10]
        W.append(v[0]), M.append(v[1:4]), S.append([[a, b, c], [b, d, e], [c, e, f]])
    return np.array(W), np.array(M), np.array(S)


THRESHOLD_D2 = chi2.ppf(0.999, 3)
REACH_D2 = THRESHOLD_D2 + max(THRESHOLD_D2, 16)  # gmm_detect.hpp, reach_for


def explaining(X, W, M, S, explain=0.9):
    """d2 to the nearest component that explains each point (inf: none within reach), and which."""
    inv, logdet = np.linalg.inv(S), np.linalg.slogdet(S)[1]
    D = X[:, None, :] - M[None]
    d2 = np.einsum('nki,kij,nkj->nk', D, inv, D)
    l = np.log(W) - 0.5 * (3 * np.log(2 * np.pi) + logdet) - 0.5 * d2
    l = np.where(d2 <= REACH_D2, l, -np.inf)
    best = l.max(1)
    with np.errstate(invalid='ignore'):
        post = np.exp(l - best[:, None])
        post /= post.sum(1, keepdims=True)
    explains = post > 1 - explain
    explains[np.arange(len(X)), l.argmax(1)] = True
    explains &= np.isfinite(l)
    d2e = np.where(explains, d2, np.inf)
    return d2e.min(1), d2e.argmin(1)


def main():
    build = sys.argv[1]
    work = sys.argv[2] if len(sys.argv) > 2 and not sys.argv[2].startswith('--') else \
        os.environ.get('OFFICE_KAPPA_DIR', '/tmp/mapdiff_office_kappa')
    sets = [a for a in sys.argv[2:] if a != work]
    mapdiff = os.path.join(build, 'bin', 'mapdiff')
    print('| seed | novelty | kappa | true | found | missed: veiled / floor / light / other '
          '| flagged static: mixed / floor / none in reach / far / other | unseen |')
    print('|---|---|---|---|---|---|---|---|')
    for seed in [int(s) for s in os.environ.get('OFFICE_KAPPA_SEEDS', '1 2 3').split()]:
        d = os.path.join(work, 'seed%d' % seed)
        station = ' '.join(open(os.path.join(d, 'stations.txt')).readline().split()[1:4])
        pose_lines = open(os.path.join(d, 'poses_true.txt')).read().splitlines()
        reference = xyz(read_ply(os.path.join(d, 'reference.ply')))
        tree = cKDTree(reference)
        for k, name in ((1, 'box'), (2, 'cylinder')):
            out, model = os.path.join(work, 'misses.ply'), os.path.join(work, 'misses.gmm')
            subprocess.run([mapdiff, 'detect', '--method', 'gmm-sdp', '--reference',
                            os.path.join(d, 'reference.ply'), '--scan',
                            os.path.join(d, 'scans', '%06d.ply' % k), '--scan-pose',
                            ' '.join(pose_lines[k].split()[1:8]), '--threads', '1', '--set',
                            'removed=false', '--set', 'reference_origin=' + station, *sets,
                            '--output', out, '--save-model', model], check=True,
                           capture_output=True)
            W, M, S = load_model(model)
            floor = [i for i in range(len(W)) if abs(M[i][2]) < 0.03 and S[i][2, 2] < 0.03 ** 2]
            scan, o = read_ply(os.path.join(d, 'scans', '%06d.ply' % k)), read_ply(out)
            R, t = pose(pose_lines[k])
            X = xyz(scan) @ R.T + t
            finite = np.isfinite(X).all(1)
            truth, flagged = (scan['change'] == 1) & finite, (o['change'] == 1) & finite
            veiled = o['veiled'] == 1
            unseen = o['unseen'] == 1 if 'unseen' in o.dtype.names else np.zeros(len(o), bool)
            missed, wrong = truth & ~flagged, ~truth & flagged
            a = (flagged == truth)[finite].mean()
            pf, pt = flagged[finite].mean(), truth[finite].mean()
            pe = pf * pt + (1 - pf) * (1 - pt)
            _, c = explaining(X[missed], W, M, S)
            v = veiled[missed]
            low = ~v & np.isin(c, floor) & (X[missed][:, 2] < 0.05)
            light = ~v & ~low & (W[c] < 0.005)
            d2w, _ = explaining(X[wrong], W, M, S)
            near = tree.query(X[wrong])[0]
            mixed = scan['edge'][wrong] == 1
            wfloor = ~mixed & (X[wrong][:, 2] < 0.05)
            none = ~mixed & ~wfloor & np.isinf(d2w)
            far = ~mixed & ~wfloor & ~none & (near > 0.05)
            print('| %d | %s | %.2f | %d | %d | %d: %d / %d / %d / %d | %d: %d / %d / %d / %d / %d | %d |' % (
                seed, name, (a - pe) / (1 - pe), truth.sum(), (truth & flagged).sum(), missed.sum(),
                v.sum(), low.sum(), light.sum(), (~(v | low | light)).sum(), wrong.sum(),
                mixed.sum(), wfloor.sum(), none.sum(), far.sum(),
                (~(mixed | wfloor | none | far)).sum(), (unseen & ~truth & finite).sum()))


if __name__ == '__main__':
    main()
