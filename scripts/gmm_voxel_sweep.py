#!/usr/bin/python3
"""The Gaussian-mixture paper's claim that its mixture does not depend on a voxel size while
3D-NDT does: kappa of the person scan of the simulated office (seed 1, true pose) for ndt-sdp
(the paper's test and our defaults) and gmm-sdp (its defaults) at each pre-processing voxel size.

usage: scripts/gmm_voxel_sweep.py BUILD OUT.png [--sizes 0.01,0.02,...] [--gmm-sizes ...]
Prints a markdown table and writes the plot (docs/gmm_voxel_sweep.png)."""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def run(cmd):
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)}: {done.stderr.strip()}")
    return done.stdout


def kappa(mapdiff, office, method, voxel, extra):
    pose = open(os.path.join(office, "poses_true.txt")).readline().split()[1:8]
    out = os.path.join(office, f"o_{method}_{voxel}.ply")
    run([mapdiff, "detect", "--method", method, "--reference", os.path.join(office, "reference.ply"),
         "--scan", os.path.join(office, "scans", "000000.ply"), "--scan-pose", " ".join(pose),
         "--threads", "1", "--set", "removed=false", "--set", f"voxel_size_m={voxel}",
         "--output", out] + sum((["--set", e] for e in extra), []))
    scored = json.loads(run([mapdiff, "eval", "--prediction", out, "--truth",
                             os.path.join(office, "scans", "000000.ply")]))
    return scored["kappa"]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("build")
    p.add_argument("png")
    p.add_argument("--sizes", default="0.01,0.02,0.05,0.1,0.2,0.3,0.4")
    p.add_argument("--gmm-sizes", default="0.01,0.02,0.05,0.1,0.2,0.3,0.4")
    a = p.parse_args()
    mapdiff = os.path.join(a.build, "bin", "mapdiff")
    sizes = [float(s) for s in a.sizes.split(",")]
    gmm_sizes = [float(s) for s in a.gmm_sizes.split(",")]
    rows = {"ndt-sdp, paper's test": ("ndt-sdp", ["probability=paper", "threshold=0.9"], sizes),
            "ndt-sdp, defaults (chi2 0.99)": ("ndt-sdp", [], sizes),
            "gmm-sdp, defaults": ("gmm-sdp", [], gmm_sizes)}
    with tempfile.TemporaryDirectory() as tmp:
        office = os.path.join(tmp, "office")
        run([mapdiff, "simulate", "--scenario", "office", "--seed", "1", "--output", office])
        results = {label: [(v, kappa(mapdiff, office, m, v, extra)) for v in vs]
                   for label, (m, extra, vs) in rows.items()}
    print("| voxel size (m) | " + " | ".join(f"{v:g}" for v in sizes) + " |")
    print("|---|" + "---|" * len(sizes))
    for label, values in results.items():
        got = dict(values)
        print(f"| {label} | " + " | ".join(f"{got[v]:.3f}" if v in got else "" for v in sizes) +
              " |")
    plt.figure(figsize=(6, 4))
    for label, values in results.items():
        plt.plot([v for v, _ in values], [k for _, k in values], "o-", label=label)
    plt.xscale("log")
    plt.xlabel("voxel size (m)")
    plt.ylabel("kappa (person scan, office seed 1)")
    plt.ylim(-0.05, 1.0)
    plt.grid(True, alpha=0.3)
    plt.legend()
    plt.tight_layout()
    plt.savefig(a.png, dpi=100)


if __name__ == "__main__":
    main()
