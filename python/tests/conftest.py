"""Shared fixtures: the built CLI (the oracle most tests compare against) and small scenes."""

import os
import pathlib
import subprocess

import numpy as np
import pytest

import mapdiff

ROOT = pathlib.Path(__file__).resolve().parents[2]


def cli_path():
    return os.environ.get("MAPDIFF_CLI", str(ROOT / "build" / "bin" / "mapdiff"))


def run_cli(*args, check=True):
    """Runs build/bin/mapdiff; returns the CompletedProcess (text)."""
    r = subprocess.run([cli_path(), *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"mapdiff {' '.join(map(str, args))} failed: {r.stderr}")
    return r


def cli_error(*args):
    """The one error line the CLI prints for bad input, without its 'mapdiff: ' prefix."""
    r = run_cli(*args, check=False)
    assert r.returncode != 0, r.stdout
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("mapdiff: "), line
    return line[len("mapdiff: "):]


@pytest.fixture(scope="session")
def cli():
    if not os.path.exists(cli_path()):
        pytest.skip(f"{cli_path()} is not built")
    return run_cli


def room(seed=0, spacing=0.05):
    """A 4 x 3 x 2.5 m room (floor and three walls) sampled on a jittered grid, in metres."""
    rng = np.random.default_rng(seed)
    u = np.arange(0.0, 4.0, spacing)
    v = np.arange(0.0, 3.0, spacing)
    h = np.arange(0.0, 2.5, spacing)
    floor = np.array([(x, y, 0.0) for x in u for y in v])
    wall_x = np.array([(0.0, y, z) for y in v for z in h])
    wall_y = np.array([(x, 0.0, z) for x in u for z in h])
    wall_y2 = np.array([(x, 3.0, z) for x in u for z in h])
    pts = np.concatenate([floor, wall_x, wall_y, wall_y2])
    return pts + rng.normal(0.0, 0.003, pts.shape)


def box(lo, hi, spacing=0.05):
    """Points on the five visible faces of an axis-aligned box (no bottom)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    out = []
    xs = np.arange(lo[0], hi[0] + 1e-9, spacing)
    ys = np.arange(lo[1], hi[1] + 1e-9, spacing)
    zs = np.arange(lo[2], hi[2] + 1e-9, spacing)
    out += [(x, y, hi[2]) for x in xs for y in ys]
    out += [(lo[0], y, z) for y in ys for z in zs] + [(hi[0], y, z) for y in ys for z in zs]
    out += [(x, lo[1], z) for x in xs for z in zs] + [(x, hi[1], z) for x in xs for z in zs]
    return np.array(out)


@pytest.fixture(scope="session")
def scene(tmp_path_factory):
    """A reference room with a crate, and a scan of it where the crate is gone and a box appeared,
    as files (PLY) and as clouds read back from them."""
    d = tmp_path_factory.mktemp("scene")
    crate = box((2.8, 2.0, 0.0), (3.4, 2.6, 0.6))
    new_box = box((1.0, 1.0, 0.0), (1.5, 1.4, 0.5))
    ref_pts = np.concatenate([room(0), crate])
    scan_pts = np.concatenate([room(1), new_box])
    ref_truth = np.concatenate([np.zeros(len(ref_pts) - len(crate)), np.ones(len(crate))])
    scan_truth = np.concatenate([np.zeros(len(scan_pts) - len(new_box)), np.ones(len(new_box))])
    ref = mapdiff.Cloud(ref_pts, {"change": ref_truth.astype(np.uint8)})
    scan = mapdiff.Cloud(scan_pts, {"change": scan_truth.astype(np.uint8)})
    mapdiff.write_cloud(str(d / "reference.ply"), ref)
    mapdiff.write_cloud(str(d / "scan.ply"), scan)
    return {
        "dir": d,
        "reference_file": d / "reference.ply",
        "scan_file": d / "scan.ply",
        "reference": mapdiff.read_cloud(str(d / "reference.ply")),
        "scan": mapdiff.read_cloud(str(d / "scan.ply")),
    }
