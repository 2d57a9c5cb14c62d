#!/usr/bin/python3
"""Summarises a scripts/bench_align_peers.sh run: per case and tool, the median in-process time,
wall and CPU time, peak memory, the pose error against the case's truth, and time ratios.

usage: /usr/bin/python3 summarize_align.py OUTPUT_DIR

Reads OUTPUT_DIR/runs.tsv (tool, case, run, wall_s, cpu_s, max_rss_kb, rc, load), the per-run
JSON under OUTPUT_DIR/reports/ and the truths OUTPUT_DIR/poses/truth_CASE.txt; writes
OUTPUT_DIR/summary.md and prints it.
"""
import json
import statistics
import sys
from pathlib import Path

import numpy as np

WHAT = {
    "mapdiff_icp": "GICP, defaults, 2 threads",
    "mapdiff_icp_1t": "GICP, defaults, 1 thread",
    "mapdiff_icp_fine": "GICP, fine_points=10000, 2 threads",
    "mapdiff_icp_fine_1t": "GICP, fine_points=10000, 1 thread",
    "mapdiff_icp_precise": "GICP, 1 cm voxels, 4 levels (tests' precise setting), 2 threads",
    "mapdiff_ndt": "NDT, defaults, 2 threads",
    "mapdiff_ndt_1t": "NDT, defaults, 1 thread",
    "pcl_icp": "PCL ICP point-to-point, 1 thread",
    "pcl_gicp": "PCL GICP, 1 thread",
    "pcl_ndt": "PCL NDT (tutorial settings), 1 thread",
    "pcl_ndt_tight": "PCL NDT, epsilon 1e-6, 100 iterations, 1 thread",
    "open3d_icp": "Open3D point-to-plane ICP, OpenMP",
    "open3d_gicp": "Open3D generalized ICP, OpenMP",
}
MAPDIFF_BASES = ["mapdiff_icp", "mapdiff_ndt", "mapdiff_icp_1t", "mapdiff_ndt_1t",
                 "mapdiff_icp_fine_1t"]


def matrix_of(report):
    m = np.array(report["matrix"], dtype=float)
    return m.reshape(4, 4)


def inner_ms(tool, report):
    """The in-process time of the comparable work: everything but reading the files."""
    return report["time_ms"] if tool.startswith("mapdiff") else report["total_ms"]


def pose_error(estimate, truth):
    d = np.linalg.inv(truth) @ estimate
    angle = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)))
    return 100 * np.linalg.norm(d[:3, 3]), angle


def converged(tool, report):
    if "converged" in report:
        return bool(report["converged"])
    return None  # Open3D reports no convergence flag


def main():
    out = Path(sys.argv[1])
    rows = [line.split("\t") for line in (out / "runs.tsv").read_text().splitlines()[1:]]
    runs, loads = {}, []
    for tool, case, run, wall, cpu, rss, rc, load in rows:
        loads.append(float(load))
        if rc != "0":
            print(f"warning: {tool} on {case} run {run} failed (rc {rc}); left out",
                  file=sys.stderr)
            continue
        report = json.loads((out / "reports" / f"{tool}_{case}_{run}.json").read_text())
        runs.setdefault(case, {}).setdefault(tool, []).append(
            (inner_ms(tool, report), float(wall), float(cpu), int(rss), report))
    source = (out / "poses" / "truth_room.source")
    room_truth = source.read_text().strip() if source.exists() else "?"
    lines = [f"# Alignment against peers ({len(loads)} runs in all; load average during the "
             f"runs {min(loads):.1f}-{max(loads):.1f}, median {statistics.median(loads):.1f})", ""]
    for case, tools in runs.items():
        truth = np.loadtxt(out / "poses" / f"truth_{case}.txt").reshape(4, 4)
        truth_name = "relative.txt" if case.startswith("velodyne") else (
            "Open3D point-to-plane on the full clouds from PCL NDT's result"
            if room_truth == "open3d_full" else "mapdiff's precise ICP")
        lines += [f"## {case} (truth: {truth_name})", "",
                  "| tool | what | in-process ms, median (min-max) | wall s | CPU s | peak RSS "
                  "MiB | error cm | error deg | converged |",
                  "|---|---|---|---|---|---|---|---|---|"]
        med, cpu = {}, {}
        for tool, rs in tools.items():
            ms = [r[0] for r in rs]
            med[tool] = statistics.median(ms)
            cpu[tool] = statistics.median(r[2] for r in rs)
            errors = [pose_error(matrix_of(r[4]), truth) for r in rs]
            t_cm = statistics.median(e[0] for e in errors)
            r_deg = statistics.median(e[1] for e in errors)
            flags = {converged(tool, r[4]) for r in rs}
            flag = "-" if flags == {None} else "/".join(sorted(str(f).lower() for f in flags))
            lines.append(
                f"| {tool} | {WHAT.get(tool, '')} | {med[tool]:.0f} ({min(ms):.0f}-{max(ms):.0f}) "
                f"| {statistics.median(r[1] for r in rs):.2f} | "
                f"{statistics.median(r[2] for r in rs):.2f} | {max(r[3] for r in rs) / 1024:.0f} "
                f"| {t_cm:.2f} | {r_deg:.3f} | {flag} |")
        bases = [b for b in MAPDIFF_BASES if b in med]
        lines += ["", "| peer in-process time / mapdiff's (medians) | "
                  + " | ".join(bases) + " |", "|---|" + "---|" * len(bases)]
        for tool in med:
            if tool.startswith("mapdiff"):
                continue
            lines.append(f"| {tool} | " + " | ".join(f"{med[tool] / med[b]:.2f}x" for b in bases)
                         + " |")
        lines += ["", "| peer CPU s (whole process) / mapdiff's (medians) | " + " | ".join(bases)
                  + " |", "|---|" + "---|" * len(bases)]
        for tool in cpu:
            if not tool.startswith("mapdiff"):
                lines.append(f"| {tool} | "
                             + " | ".join(f"{cpu[tool] / cpu[b]:.2f}x" for b in bases) + " |")
        lines.append("")
    extra = out / "logs" / "velodyne_open3d_full.json"
    if extra.exists():
        r = json.loads(extra.read_text())
        t_cm, r_deg = pose_error(matrix_of(r), np.loadtxt(out / "poses" / "truth_velodyne.txt"))
        lines.append(f"The room's truth procedure (Open3D point-to-plane, full clouds, 5 cm gate, "
                     f"200 iterations) on the Velodyne pair, started from relative.txt, ends "
                     f"{t_cm:.2f} cm / {r_deg:.3f} deg from relative.txt.")
    text = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
