#!/usr/bin/python3
"""Summarises a scripts/bench_peers.sh run: medians, peak memory, ratios and answer agreement.

usage: /usr/bin/python3 summarize.py OUTPUT_DIR THRESHOLD_M VOXEL_M

Reads OUTPUT_DIR/runs.tsv (tool, run, wall_s, max_rss_kb, rc), the per-run JSON reports under
OUTPUT_DIR/reports/ and the answers the last run of each tool left; writes OUTPUT_DIR/summary.md
and prints it.
"""
import json
import statistics
import sys
from pathlib import Path

import numpy as np

PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
             "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
             "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
             "float64": "f8"}


def read_ply(path):
    """The vertex element of a binary little-endian PLY as a numpy record array."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    fields, count = [], None
    for line in data[:end].decode("ascii").splitlines():
        words = line.split()
        if words[:1] == ["format"] and words[1] != "binary_little_endian":
            raise ValueError(f"{path}: {words[1]} PLY not supported here")
        if words[:2] == ["element", "vertex"]:
            count = int(words[2])
        elif words[:1] == ["element"] and count is not None:
            break  # only the vertex element, which mapdiff writes first
        elif words[:1] == ["property"] and count is not None:
            fields.append((words[2], "<" + PLY_TYPES[words[1]]))
    return np.frombuffer(data, dtype=np.dtype(fields), count=count, offset=end)


def read_cloudcompare_asc(path, column):
    """One column of a CloudCompare ASC export, found by its header name."""
    with open(path) as f:
        header = f.readline().lstrip("/").strip()
    names = [n.strip() for n in header.split(",")] if "," in header else header.split()
    values = np.loadtxt(path, comments="//", delimiter="," if "," in header else None)
    return values[:, names.index(column)], names


def mapdiff_compute_ms(report):
    """Everything mapdiff timed except writing the output: frame, build, detect stages."""
    t = report["timings_ms"]
    return sum(v for k, v in t.items() if k not in ("total", "write"))


def disagreement(name, ours, theirs_distance, threshold, our_score, max_distance):
    theirs = theirs_distance > threshold
    differ = np.flatnonzero(ours != theirs)
    lines = [f"- {name}: {len(differ)} of {len(ours)} scan points disagree on `change` "
             f"(mapdiff {int(ours.sum())} changed, {name} {int(theirs.sum())} with distance > "
             f"{threshold} m)"]
    exact = theirs_distance < max_distance
    err = np.abs(our_score[exact] - theirs_distance[exact])
    lines.append(f"  - |mapdiff score - {name} distance| where {name} < {max_distance} m: "
                 f"max {err.max():.3g} m, mean {err.mean():.3g} m")
    for i in differ[:10]:
        lines.append(f"  - point {i}: mapdiff score {our_score[i]:.9g}, change {int(ours[i])}; "
                     f"{name} distance {theirs_distance[i]:.9g}")
    return lines


def main():
    out, threshold, voxel = Path(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
    runs = {}
    for line in (out / "runs.tsv").read_text().splitlines()[1:]:
        tool, run, wall, rss, rc = line.split("\t")
        if rc != "0":
            sys.exit(f"{tool} run {run} failed (rc {rc}); see {out}/logs")
        runs.setdefault(tool, []).append((int(run), float(wall), int(rss)))

    def report(tool, run):
        return json.loads((out / "reports" / f"{tool}_{run}.json").read_text().strip())

    inner = {  # the in-process time of the comparable work, per tool
        "mapdiff_c2c": lambda r: mapdiff_compute_ms(r),
        "mapdiff_c2c_both": lambda r: mapdiff_compute_ms(r),
        "open3d_c2c": lambda r: r["distance_ms"],
        "mapdiff_xor": lambda r: mapdiff_compute_ms(r),
        "mapdiff_xor_both": lambda r: mapdiff_compute_ms(r),
        "pcl_octree_change": lambda r: r["detect_ms"],
    }
    what = {
        "mapdiff_c2c": "build + detect, scan side (removed=false)",
        "mapdiff_c2c_both": "build + detect, both sides (default)",
        "open3d_c2c": "compute_point_cloud_distance",
        "cloudcompare_c2c": "(not separable: whole run)",
        "mapdiff_xor": "build + detect, scan side (removed=false)",
        "mapdiff_xor_both": "build + detect, both sides (default)",
        "pcl_octree_change": "box + both buffers + getPointIndicesFromNewVoxels",
    }
    med = {}
    lines = [f"# Peer comparison ({len(next(iter(runs.values())))} runs per tool)", "",
             "| tool | wall s, median (min-max) | in-process ms, median (min-max) | what the "
             "in-process time covers | peak RSS MiB (max over runs) |",
             "|---|---|---|---|---|"]
    for tool, rs in runs.items():
        walls = [w for _, w, _ in rs]
        rss = max(r for _, _, r in rs) / 1024
        cell = "-"
        if tool in inner:
            ms = [inner[tool](report(tool, run)) for run, _, _ in rs]
            med[tool + ":inner"] = statistics.median(ms)
            cell = f"{statistics.median(ms):.0f} ({min(ms):.0f}-{max(ms):.0f})"
        med[tool] = statistics.median(walls)
        lines.append(f"| {tool} | {med[tool]:.2f} ({min(walls):.2f}-{max(walls):.2f}) | {cell} | "
                     f"{what.get(tool, '')} | {rss:.0f} |")

    def ratio(label, a, b):
        if a in med and b in med:
            lines.append(f"| {label} | {med[a] / med[b]:.1f}x |")

    lines += ["", "| ratio (peer / mapdiff, medians) | |", "|---|---|"]
    ratio("Open3D distance call / mapdiff c2c build+detect", "open3d_c2c:inner", "mapdiff_c2c:inner")
    ratio("Open3D whole script / mapdiff c2c whole CLI run", "open3d_c2c", "mapdiff_c2c")
    ratio("CloudCompare whole run / mapdiff c2c whole CLI run", "cloudcompare_c2c", "mapdiff_c2c")
    ratio("Open3D distance call / mapdiff c2c both sides", "open3d_c2c:inner",
          "mapdiff_c2c_both:inner")
    ratio("PCL detector / mapdiff xor build+detect", "pcl_octree_change:inner", "mapdiff_xor:inner")
    ratio("PCL whole program / mapdiff xor whole CLI run", "pcl_octree_change", "mapdiff_xor")

    lines += ["", "## Answer agreement", ""]
    if (out / "mapdiff_c2c.ply").exists():
        scan = read_ply(out / "mapdiff_c2c.ply")
        change, score = scan["change"].astype(bool), scan["score"].astype(np.float64)
        max_distance = 1.0  # c2c's default max_distance_m, used by the script
        if (out / "open3d_dist.npy").exists():
            lines += disagreement("Open3D", change, np.load(out / "open3d_dist.npy"), threshold,
                                  score, max_distance)
        asc = out / "cloudcompare" / "scan_C2C_DIST.asc"
        if asc.exists():
            dist, names = read_cloudcompare_asc(asc, "C2C_absolute_distances")
            lines.append(f"- CloudCompare ASC columns: {names}")
            lines += disagreement("CloudCompare", change, dist, threshold, score, max_distance)
    if (out / "mapdiff_xor.ply").exists() and (out / "pcl_new.txt").exists():
        ours = set(np.flatnonzero(read_ply(out / "mapdiff_xor.ply")["change"]).tolist())
        theirs = set(np.loadtxt(out / "pcl_new.txt", dtype=np.int64, ndmin=1).tolist())
        pcl = report("pcl_octree_change", runs["pcl_octree_change"][-1][0])
        lines.append(f"- xor (voxel {voxel} m): mapdiff {len(ours)} new points, PCL {len(theirs)} "
                     f"new-voxel points; only mapdiff {len(ours - theirs)}, only PCL "
                     f"{len(theirs - ours)} (PCL depth {pcl['depth']}, box min {pcl['box_min']}, "
                     f"max {pcl['box_max']})")
    text = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
