#!/usr/bin/python3
"""How steady gmm-sdp's office kappas are against split-EM's path (docs/reproduction.md, "Splits
ranked by mass"): per seed and draw, N random reference points that the veil filter did
not flag are left out of the file (numpy default_rng(100 + draw), the draws of gmm_perturb.py's
`office`), the reference's mixture is built once (`--save-model`, on the box scan) and the box
and cylinder scans are scored against it (the "new" direction of office_kappa.sh; the "gone"
direction of these two scores the same points against the same mixture). N = 0 runs each seed
once, unperturbed. Needs the seeds of scripts/office_kappa.sh (OFFICE_KAPPA_DIR,
OFFICE_KAPPA_SEEDS as there). Usage:
    scripts/gmm_path.py BUILD_DIR N DRAWS [--set k=v ...]
Prints one row per (seed, draw): box and cylinder kappa, components and cost (eq. 6) of the
mixture, and a summary: (seed, draw) pairs with both kappas >= 0.8, and per seed the spread.
"""
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location('perturb', os.path.join(HERE, 'gmm_perturb.py'))
perturb = importlib.util.module_from_spec(spec)
spec.loader.exec_module(perturb)
misses = perturb.misses


def kappa(mapdiff, out, truth):
    r = subprocess.run([mapdiff, 'eval', '--prediction', out, '--truth', truth], check=True,
                       capture_output=True).stdout
    return json.loads(r)['kappa']


def model_figures(path):
    k, cost = 0, float('nan')
    for line in open(path):
        if line.startswith('components '):
            k = int(line.split()[1])
        elif line.startswith('cost '):
            cost = float(line.split()[1])
    return k, cost


def run(mapdiff, seed, reference, sets, tmp):
    d, station, poses = perturb.seed_files(seed)
    model = os.path.join(tmp, 'path.gmm')
    out, kappas = os.path.join(tmp, 'path.ply'), []
    for k in (1, 2):
        scan = os.path.join(d, 'scans', '%06d.ply' % k)
        source = (['--reference', reference, '--save-model', model] if k == 1 else
                  ['--model', model])
        perturb.detect(mapdiff, [*source, '--scan', scan, '--scan-pose', poses[k], '--set',
                                 'removed=false', '--set',
                                 'reference_origin=' + ' '.join(station[:3]), *sets, '--output',
                                 out])
        kappas.append(kappa(mapdiff, out, scan))
    return kappas, model_figures(model)


def main():
    build, n, draws, rest = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4:]
    mapdiff = os.path.join(build, 'bin', 'mapdiff')
    sets = rest
    os.makedirs(perturb.TMP, exist_ok=True)
    tmp = tempfile.mkdtemp(dir=perturb.TMP)  # runs side by side do not share files
    print('| seed | draw | box kappa | cylinder kappa | components | cost |')
    print('|---|---|---|---|---|---|')
    rows = []
    for seed in perturb.SEEDS:
        d, _, _ = perturb.seed_files(seed)
        ref = misses.read_ply(os.path.join(d, 'reference.ply'))
        path = os.path.join(d, 'reference.ply')
        if n:
            flags = os.path.join(perturb.TMP, 'veiled_%d.npy' % seed)
            if not os.path.exists(flags):
                np.save(flags, perturb.filter_flags(mapdiff, seed))
            outside = np.flatnonzero(~np.load(flags))
        for draw in range(draws if n else 1):
            if n:
                keep = np.ones(len(ref), bool)
                keep[np.random.default_rng(100 + draw).choice(outside, n, replace=False)] = False
                path = os.path.join(tmp, 'path_reference.ply')
                perturb.write_ply(path, ref[keep])
            (kb, kc), (k, cost) = run(mapdiff, seed, path, sets, tmp)
            rows.append((seed, kb, kc))
            print('| %d | %d | %.3f | %.3f | %d | %.1f |' % (seed, draw, kb, kc, k, cost),
                  flush=True)
    shutil.rmtree(tmp)
    both = sum(kb >= 0.8 and kc >= 0.8 for _, kb, kc in rows)
    box, cyl = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
    print('both >= 0.8: %d of %d; box mean %.3f min %.3f; cylinder mean %.3f min %.3f' %
          (both, len(rows), box.mean(), box.min(), cyl.mean(), cyl.min()))
    for seed in perturb.SEEDS:
        b = [r[1] for r in rows if r[0] == seed]
        c = [r[2] for r in rows if r[0] == seed]
        print('seed %d: box %.2f to %.2f, cylinder %.2f to %.2f' % (seed, min(b), max(b), min(c),
                                                                     max(c)))


if __name__ == '__main__':
    main()
