#!/usr/bin/env python3
"""Per true change: which clusters lay on it, in which scans, how they were labelled and scored.

Reads the CSVs `mapdiff train --dump DIR` writes (clusters.csv, truth.csv) and prints, for the
sorties of one set (test by default):
  - per true change (seed, object, kind): scans in which a cluster had members on it, those
    clusters' share of members on it, labels (dynamic when more than half on changes), forest
    scores (median, max), members, and how many were confirmed at each dumped operating point;
  - where the lost clusters go: on-change clusters labelled static by the share rule, dynamic ones
    scored below the operating point, by kind;
  - the features of dynamic clusters the forest scores high against low ones (medians).

    scripts/plant_object_analysis.py DIR [--set test] [--threshold T]
"""
import argparse
import csv
import sys
from collections import defaultdict

import numpy as np


def read(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.exit(f"{path}: no rows")
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--set", default="test")
    ap.add_argument("--threshold", type=float, default=None,
                    help="forest operating point for 'scored low' (default: the first dumped)")
    a = ap.parse_args()
    clusters = [r for r in read(f"{a.dir}/clusters.csv") if r["set"] == a.set]
    truth = [r for r in read(f"{a.dir}/truth.csv") if r["set"] == a.set]
    confirmed_cols = [c for c in clusters[0] if c.startswith("confirmed_")]
    thr = a.threshold if a.threshold is not None else float(confirmed_cols[0].split("_")[1])
    first_feature = list(clusters[0]).index("appearing")
    features = list(clusters[0])[first_feature:]

    by_object = defaultdict(list)
    for r in clusters:
        if int(r["top_object"]) >= 0:
            by_object[(r["seed"], int(r["top_object"]), r["appeared"] == "1")].append(r)

    print(f"set {a.set}: {len(clusters)} clusters, {len(truth)} true changes, "
          f"'low' = forest score < {thr:.3f}")
    head = (f"{'seed':>4} {'obj':>4} {'kind':>5} {'seen':>4} {'scans':>5} {'clus':>4} "
            f"{'share':>5} {'dyn':>4} {'mem':>5} {'score_med':>9} {'score_max':>9} "
            f"{'dyn_low':>7} " + " ".join(f"{c[10:]:>7}" for c in confirmed_cols) + "  range")
    print(head)
    lost = defaultdict(int)
    for t in sorted(truth, key=lambda t: (t["seed"], t["appearing"], int(t["object"]))):
        app = t["appearing"] == "1"
        rows = by_object.get((t["seed"], int(t["object"]), app), [])
        scans = len({r["scan"] for r in rows})
        share = [int(r["top_members"]) / int(r["members"]) for r in rows]
        dyn = [r for r in rows if r["label"] == "1"]
        scores = [float(r["score"]) for r in dyn]
        conf = [sum(r[c] == "1" for r in dyn) for c in confirmed_cols]
        rng = [float(r["range_mean"]) for r in dyn]
        print(f"{t['seed']:>4} {t['object']:>4} {'app' if app else 'gone':>5} {t['seen_in']:>4} "
              f"{scans:>5} {len(rows):>4} "
              f"{(np.median(share) if share else 0):5.2f} {len(dyn):>4} "
              f"{(int(np.median([int(r['members']) for r in dyn])) if dyn else 0):>5} "
              f"{(np.median(scores) if scores else 0):9.3f} {(max(scores) if scores else 0):9.3f} "
              f"{sum(s < thr for s in scores):>7} " + " ".join(f"{c:>7}" for c in conf) +
              (f"  {np.median(rng):.1f} m" if rng else ""))
        for r in rows:
            kind = "app" if app else "gone"
            if r["label"] == "0":
                lost[(kind, "static label")] += 1
            elif float(r["score"]) < thr:
                lost[(kind, "dynamic, low score")] += 1
            else:
                lost[(kind, "dynamic, passed")] += 1

    print("\nclusters with members on a change (by the change holding most of them):")
    for k in sorted(lost):
        print(f"  {k[0]:>5} {k[1]:<20} {lost[k]}")
    stat_on = [r for r in clusters if r["label"] == "0" and int(r["on_change"]) > 0]
    if stat_on:
        sh = np.array([int(r["on_change"]) / int(r["members"]) for r in stat_on])
        print(f"static-labelled clusters with members on changes: {len(stat_on)}, share on "
              f"change: median {np.median(sh):.2f}, 90th pct {np.percentile(sh, 90):.2f}; "
              f"members on change in them: {sum(int(r['on_change']) for r in stat_on)} of "
              f"{sum(int(r['on_change']) for r in clusters)} on-change members in all clusters")

    print("\nmedian features: dynamic clusters scored high / dynamic scored low / static, by kind")
    for app in ("1", "0"):
        dyn = [r for r in clusters if r["label"] == "1" and r["appeared"] == app]
        st = [r for r in clusters if r["label"] == "0" and r["appeared"] == app]
        hi = [r for r in dyn if float(r["score"]) >= thr]
        lo = [r for r in dyn if float(r["score"]) < thr]
        print(f"{'appearing' if app == '1' else 'disappearing'}: dynamic {len(dyn)} "
              f"(high {len(hi)}, low {len(lo)}), static {len(st)}")
        for f in features[1:]:
            med = [np.median([float(r[f]) for r in g]) if g else float("nan")
                   for g in (hi, lo, st)]
            print(f"  {f:<16} {med[0]:10.4g} {med[1]:10.4g} {med[2]:10.4g}")


if __name__ == "__main__":
    main()
