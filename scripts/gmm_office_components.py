#!/usr/bin/python3
"""Which mixture components explain the office points gmm-sdp misses or flags wrongly, and what
their reference points are (docs/reproduction.md, "Field of view; what is left"). Needs numpy and
scipy and the seeds that scripts/office_kappa.sh simulates. Usage:
    scripts/gmm_office_components.py BUILD_DIR SEED:SCAN... [--set k=v ...]
(e.g. `build 2:1 3:2`: seed 2's box, seed 3's cylinder; OFFICE_KAPPA_DIR as office_kappa.sh).

For each case it runs the "new" direction (as gmm_office_misses.py), saves the model, assigns every
reference point (mixed pixels included) to its most probable component (eq. 4's numerator), and
prints, per component that explains missed true points: how many, their median d2, the component's
weight, mean and standard deviations (principal axes), and its reference points: all, those the
veil filter found (core/veil.hpp, from the station), those with the simulator's `edge` flag. Then
the components that explain the flagged static points, and every component whose reference points
are more than 30 % mixed pixels (filter or `edge`).
"""
import importlib.util
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location('misses', os.path.join(HERE, 'gmm_office_misses.py'))
misses = importlib.util.module_from_spec(spec)
spec.loader.exec_module(misses)


def owners(X, W, M, S):
    inv, logdet = np.linalg.inv(S), np.linalg.slogdet(S)[1]
    out = np.empty(len(X), int)
    for a in range(0, len(X), 5000):
        D = X[a:a + 5000, None, :] - M[None]
        l = np.log(W) - 0.5 * logdet - 0.5 * np.einsum('nki,kij,nkj->nk', D, inv, D)
        out[a:a + 5000] = l.argmax(1)
    return out


def run(mapdiff, args):
    subprocess.run([mapdiff, 'detect', '--method', 'gmm-sdp', '--threads', '1', *args], check=True,
                   capture_output=True)


def main():
    build = sys.argv[1]
    cases = [a for a in sys.argv[2:] if ':' in a and not a.startswith('--')]
    sets = [a for a in sys.argv[2:] if a not in cases]
    work = os.environ.get('OFFICE_KAPPA_DIR', '/tmp/mapdiff_office_kappa')
    mapdiff = os.path.join(build, 'bin', 'mapdiff')
    tmp = os.path.join(work, 'components')
    os.makedirs(tmp, exist_ok=True)
    for case in cases:
        seed, k = (int(v) for v in case.split(':'))
        d = os.path.join(work, 'seed%d' % seed)
        station = open(os.path.join(d, 'stations.txt')).readline().split()[1:8]
        pose_lines = open(os.path.join(d, 'poses_true.txt')).read().splitlines()
        ref_cloud = misses.read_ply(os.path.join(d, 'reference.ply'))
        ref = misses.xyz(ref_cloud)
        # The reference's mixed pixels: the reference as a scan from its station, every point
        # flagged (threshold ~0, one component), so the `veiled` field is the filter's verdict.
        run(mapdiff, ['--reference', os.path.join(d, 'reference.ply'), '--scan',
                      os.path.join(d, 'reference_local.ply'), '--scan-pose', ' '.join(station),
                      '--set', 'removed=false', '--set', 'threshold=0.0000001', '--set',
                      'veil_surface=false', '--set', 'field_of_view=false', '--set',
                      'max_components=1', '--output', os.path.join(tmp, 'veiled.ply')])
        ref_veiled = misses.read_ply(os.path.join(tmp, 'veiled.ply'))['veiled'] == 1
        ref_edge = ref_cloud['edge'] == 1
        out, model = os.path.join(tmp, 'new.ply'), os.path.join(tmp, 'new.gmm')
        run(mapdiff, ['--reference', os.path.join(d, 'reference.ply'), '--scan',
                      os.path.join(d, 'scans', '%06d.ply' % k), '--scan-pose',
                      ' '.join(pose_lines[k].split()[1:8]), '--set', 'removed=false', '--set',
                      'reference_origin=' + ' '.join(station[:3]), *sets, '--output', out,
                      '--save-model', model])
        W, M, S = misses.load_model(model)
        own = owners(ref, W, M, S)
        scan, o = misses.read_ply(os.path.join(d, 'scans', '%06d.ply' % k)), misses.read_ply(out)
        R, t = misses.pose(pose_lines[k])
        X = misses.xyz(scan) @ R.T + t
        finite = np.isfinite(X).all(1)
        truth, flagged = (scan['change'] == 1) & finite, (o['change'] == 1) & finite
        missed, wrong = truth & ~flagged, ~truth & flagged
        print('== seed %d scan %d: %d components; reference: %d mixed pixels by the filter, %d edge'
              % (seed, k, len(W), ref_veiled.sum(), ref_edge.sum()))
        d2m, cm = misses.explaining(X[missed], W, M, S)
        print('%d missed true points, by the component that explains them (inf: none, veiled):'
              % missed.sum())
        for c, n in sorted(zip(*np.unique(cm, return_counts=True)), key=lambda a: -a[1]):
            sd = np.sqrt(np.linalg.eigvalsh(S[c]))
            mine, at = own == c, cm == c
            print('  component %2d: %3d missed, d2 median %.1f; weight %.5f, mean %s, sd %s m; '
                  'reference points %d: filter %d, edge %d' % (
                      c, n, np.median(d2m[at]), W[c], np.round(M[c], 2), np.round(sd, 3),
                      mine.sum(), (mine & ref_veiled).sum(), (mine & ref_edge).sum()))
        d2w, cw = misses.explaining(X[wrong], W, M, S)
        within = np.isfinite(d2w)
        print('%d flagged static points: %d with no component in reach, %d edge; by component:'
              % (wrong.sum(), (~within).sum(), (scan['edge'][wrong] == 1).sum()))
        for c, n in sorted(zip(*np.unique(cw[within], return_counts=True)), key=lambda a: -a[1])[:8]:
            print('  component %2d: %3d, weight %.5f' % (c, n, W[c]))
        print('components whose reference points are over 30 % mixed pixels:')
        for c in range(len(W)):
            mine = own == c
            n = mine.sum()
            if n and max((mine & ref_veiled).sum(), (mine & ref_edge).sum()) > 0.3 * n:
                print('  component %2d: weight %.5f, %d reference points: filter %.2f, edge %.2f, '
                      'sd %s m' % (c, W[c], n, (mine & ref_veiled).sum() / n,
                                   (mine & ref_edge).sum() / n,
                                   np.round(np.sqrt(np.linalg.eigvalsh(S[c])), 3)))


if __name__ == '__main__':
    main()
