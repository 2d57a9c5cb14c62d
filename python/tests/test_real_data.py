"""On the real recordings in ../shared/data/real (skipped when absent): the bindings read,
write, detect and align as the CLI does on the same files."""

import json
import os
import pathlib

import numpy as np
import pytest

import mapdiff

REAL = pathlib.Path(os.environ.get(
    "MAPDIFF_REAL_DATA", pathlib.Path(__file__).resolve().parents[3] / "shared" / "data" / "real"))


def real(*parts):
    p = REAL.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} is absent")
    return p


def test_las_round_trip_keeps_the_utm_coordinates(tmp_path):
    src = real("las-reader", "Haystack_Rock.las")
    c = mapdiff.read_cloud(str(src))
    assert len(c) > 0 and np.abs(c.origin).max() > 1e4  # UTM: kept through the origin
    mapdiff.write_cloud(str(tmp_path / "copy.las"), c)
    back = mapdiff.read_cloud(str(tmp_path / "copy.las"))
    assert np.array_equal(back.points, c.points)
    for name, values in c.fields.items():
        assert np.array_equal(back.field(name), values), name


def test_detect_on_the_room_pair_equals_the_cli(tmp_path, cli):
    ref, scan = real("pcl-room", "room_scan1.pcd"), real("pcl-room", "room_scan2.pcd")
    cli("detect", "--method", "c2c", "--reference", ref, "--scan", scan, "--output",
        tmp_path / "o.pcd", "--removed", tmp_path / "g.pcd")
    r = mapdiff.detect("c2c", mapdiff.read_cloud(str(ref)), mapdiff.read_cloud(str(scan)))
    out, gone = mapdiff.read_cloud(str(tmp_path / "o.pcd")), mapdiff.read_cloud(str(tmp_path / "g.pcd"))
    assert np.array_equal(r.change, out.field("change"))
    assert np.array_equal(r.score, out.field("score"), equal_nan=True)
    assert np.array_equal(r.removed, gone.field("change"))


def test_align_on_the_velodyne_pair_equals_the_cli(cli):
    d = real("fast_gicp-velodyne")
    ref, scan = d / "251370668.pcd", d / "251371071.pcd"
    theirs = json.loads(cli("align", "--reference", ref, "--scan", scan, "--json",
                            "--threads", 1, "--allow-unconverged").stdout)
    ours = mapdiff.align(mapdiff.read_cloud(str(ref)), mapdiff.read_cloud(str(scan)), threads=1)
    assert ours.converged == theirs["converged"]
    assert np.allclose(ours.pose, np.array(theirs["matrix"]), atol=1e-9)
    assert ours.fitness == pytest.approx(theirs["fitness"])
