"""evaluate against hand-counted confusions and the CLI, align on a known transform, simulate's
truth against its own clouds and against the CLI's files."""

import json
import math

import numpy as np
import pytest

import mapdiff
from conftest import box, cli_error, room


def test_evaluate_hand_counted():
    pred = np.array([1, 1, 0, 0, 1, 0, 0, 0], dtype=np.uint8)
    truth = np.array([1, 0, 0, 1, 1, 0, 0, 0], dtype=np.uint8)
    m = mapdiff.evaluate(pred, truth)
    assert (m["tp"], m["fp"], m["fn"], m["tn"]) == (2, 1, 1, 4)
    assert m["precision"] == pytest.approx(2 / 3)
    assert m["recall"] == pytest.approx(2 / 3)
    assert m["f1"] == pytest.approx(2 / 3)
    assert m["iou"] == pytest.approx(2 / 4)
    assert m["accuracy"] == pytest.approx(6 / 8)
    po, pe = 6 / 8, (3 / 8) * (3 / 8) + (5 / 8) * (5 / 8)
    assert m["kappa"] == pytest.approx((po - pe) / (1 - pe))
    assert m["sa"] == pytest.approx(4 / 5) and m["da"] == pytest.approx(2 / 3)
    assert m["aa"] == pytest.approx(math.sqrt(4 / 5 * 2 / 3))
    # A mask leaves entries out; nothing predicted leaves precision undefined (NaN).
    masked = mapdiff.evaluate(pred, truth, valid=np.array([1, 1, 1, 1, 0, 0, 0, 0]))
    assert (masked["tp"], masked["fp"], masked["fn"], masked["tn"]) == (1, 1, 1, 1)
    assert math.isnan(mapdiff.evaluate(np.zeros(3), np.array([1, 0, 0]))["precision"])
    with pytest.raises(ValueError, match="holds 2.0+ at point 1; expected 0 or 1"):
        mapdiff.evaluate(np.array([0, 2]), np.array([0, 1]))
    with pytest.raises(ValueError, match="3 labels, but truth has 2"):
        mapdiff.evaluate(np.zeros(3), np.zeros(2))


def test_evaluate_clouds_equals_the_cli(tmp_path, cli):
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 10, (300, 3))
    pts[7] = np.nan  # NaN points of the prediction are left out
    pred = mapdiff.Cloud(pts, {"change": rng.integers(0, 2, 300).astype(np.uint8)})
    truth = mapdiff.Cloud(pts, {"change": rng.integers(0, 2, 300).astype(np.uint8)})
    mapdiff.write_cloud(str(tmp_path / "p.ply"), pred)
    mapdiff.write_cloud(str(tmp_path / "t.ply"), truth)
    expected = json.loads(cli("eval", "--prediction", tmp_path / "p.ply", "--truth",
                              tmp_path / "t.ply").stdout)
    got = mapdiff.evaluate(mapdiff.read_cloud(str(tmp_path / "p.ply")),
                           mapdiff.read_cloud(str(tmp_path / "t.ply")))
    assert got["evaluated_points"] == 299 == expected["evaluated_points"]
    for k, v in expected.items():
        assert got[k] == pytest.approx(v), k
    # A field that is not 0/1, in a file: the CLI's message, naming the file.
    bad = mapdiff.Cloud(pts, {"change": np.full(300, 3, dtype=np.uint8)})
    mapdiff.write_cloud(str(tmp_path / "bad.ply"), bad)
    with pytest.raises(ValueError) as e:
        mapdiff.evaluate(mapdiff.read_cloud(str(tmp_path / "bad.ply")), truth)
    assert str(e.value) == cli_error("eval", "--prediction", tmp_path / "bad.ply", "--truth",
                                     tmp_path / "t.ply")
    with pytest.raises(ValueError, match="no field 'label'"):
        mapdiff.evaluate(pred, truth, truth_field="label")


def rotation_z(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


@pytest.mark.parametrize("method", ["icp", "ndt"])
def test_align_recovers_a_known_transform(method):
    pts = np.concatenate([room(2), box((2.5, 1.0, 0.0), (3.0, 1.6, 0.8)),
                          box((0.8, 2.0, 0.0), (1.2, 2.3, 1.2))])
    truth = np.eye(4)
    truth[:3, :3] = rotation_z(3.0)
    truth[:3, 3] = [0.15, -0.10, 0.03]
    # scan = truth^-1 applied to the reference: align must find truth (scan -> reference).
    inv = np.linalg.inv(truth)
    scan_pts = pts @ inv[:3, :3].T + inv[:3, 3]
    r = mapdiff.align(mapdiff.Cloud(pts), mapdiff.Cloud(scan_pts), method=method)
    assert r.converged, r.message
    assert r.fitness > 0.9
    assert np.max(np.abs(r.pose[:3, 3] - truth[:3, 3])) < 0.01
    cos = (np.trace(r.pose[:3, :3].T @ truth[:3, :3]) - 1) / 2
    assert math.degrees(math.acos(min(1.0, cos))) < 0.2
    assert r.pose.shape == (4, 4) and len(r.pose_xyz_quat) == 7


def test_align_errors():
    c = mapdiff.Cloud(room(0))
    with pytest.raises(ValueError, match="unknown parameter 'voxel' for method align"):
        mapdiff.align(c, c, voxel=0.1)
    with pytest.raises(ValueError, match="method"):
        mapdiff.align(c, c, method="sgd")
    assert [p["key"] for p in mapdiff.align_parameters()][0] == "voxel_size_m"


def test_simulate_truth_is_consistent(tmp_path, cli):
    overrides = {"sweep_period_s": 0.5}
    s = mapdiff.simulate("office", 4, **overrides)
    assert s["scenario"] == "office" and s["seed"] == 4
    assert s["parameters"]["sweep_period_s"] in ("0.5", "0.50", "0.500000")
    assert len(s["scans"]) == len(s["poses"]) == len(s["true_poses"]) == len(s["times_s"]) > 0
    kinds = {o["id"]: o["kind"] for o in s["objects"]}
    # Reference: change = 1 exactly on points of objects removed or moved away.
    ref = s["reference"]
    ids = ref.field("object_id")
    gone = np.isin(ids, [i for i, k in kinds.items() if k in ("removed", "moved")])
    assert np.array_equal(ref.field("change") == 1, gone)
    # Scans: change = 1 exactly on appeared or moved objects, and an object has points in
    # exactly the scans its truth lists.
    here = [i for i, k in kinds.items() if k in ("appeared", "moved")]
    for k, scan in enumerate(s["scans"]):
        sid = scan.field("object_id")
        assert np.array_equal(scan.field("change") == 1, np.isin(sid, here))
        for o in s["objects"]:
            assert (sid == o["id"]).any() == (k in o["scans"]), (o["name"], k)
    # The reference is its scans moved by their station poses, in order.
    merged = np.concatenate([c.points @ p[:3, :3].T + p[:3, 3]
                             for c, p in zip(s["reference_scans"], s["station_poses"])])
    assert np.allclose(merged, ref.points, atol=1e-3)
    # The CLI writes the same clouds for the same seed and overrides.
    cli("simulate", "--scenario", "office", "--seed", 4, "--set", "sweep_period_s=0.5",
        "--output", tmp_path / "office")
    assert np.array_equal(mapdiff.read_cloud(str(tmp_path / "office" / "reference.ply")).points,
                          ref.points)
    first = mapdiff.read_cloud(str(tmp_path / "office" / "scans" / "000000.ply"))
    assert np.array_equal(first.points, s["scans"][0].points)
    assert np.array_equal(first.field("change"), s["scans"][0].field("change"))
    truth = json.loads((tmp_path / "office" / "truth.json").read_text())
    assert [o["id"] for o in truth["objects"]] == [o["id"] for o in s["objects"]]


def test_simulate_errors_and_listing(cli):
    with pytest.raises(ValueError) as e:
        mapdiff.simulate("moon", 1)
    assert str(e.value) == cli_error("simulate", "--scenario", "moon", "--output", "/tmp/x_never")
    with pytest.raises(ValueError, match="no_such_key"):
        mapdiff.simulate("office", 1, no_such_key=1)
    names = [s["name"] for s in mapdiff.scenarios()]
    assert "office" in names and "hall" in names
