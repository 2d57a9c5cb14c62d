"""detect, models and methods() against the CLI on the same files: the same change and score
arrays, the same removed set, the same models, and the same error messages."""

import json
import threading
import sys

import numpy as np
import pytest

import mapdiff
from conftest import cli_error

POSE = "0.02 -0.01 0.0 0 0 0.00872653549 0.999961923"  # 1 degree about z, a few cm
# Methods quick enough for a test, with settings that exercise the parameter path.
CASES = [
    ("c2c", {"threshold_m": 0.08}),
    ("xor-overlap", {}),
    ("ndt-sdp", {"voxel_size_m": 0.25}),
    ("ndt-class", {}),
]


def cli_detect(cli, scene, method, params, tmp, pose=None, extra=()):
    args = ["detect", "--method", method, "--reference", scene["reference_file"],
            "--scan", scene["scan_file"], "--output", tmp / "out.ply",
            "--removed", tmp / "gone.ply", "--report", tmp / "report.json", *extra]
    if pose:
        args += ["--scan-pose", pose]
    for k, v in params.items():
        args += ["--set", f"{k}={v}"]
    cli(*args)
    return (mapdiff.read_cloud(str(tmp / "out.ply")), mapdiff.read_cloud(str(tmp / "gone.ply")),
            json.loads((tmp / "report.json").read_text()))


@pytest.mark.parametrize("method,params", CASES)
def test_detect_equals_the_cli(tmp_path, cli, scene, method, params):
    out, gone, report = cli_detect(cli, scene, method, params, tmp_path, POSE)
    r = mapdiff.detect(method, scene["reference"], scene["scan"], scan_pose=POSE, **params)
    assert r.method == method
    assert np.array_equal(r.change, out.field("change"))
    assert np.array_equal(r.score, out.field("score"), equal_nan=True)
    assert np.array_equal(r.removed, gone.field("change"))
    assert np.array_equal(r.removed_score, gone.field("score"), equal_nan=True)
    assert np.array_equal(r.observed, gone.field("observed"))
    assert np.array_equal(r.removed_indices, np.flatnonzero(gone.field("change")))
    assert r.scan_changed == report["scan_changed"] > 0
    assert r.reference_changed == report["reference_changed"]
    for k, v in report["parameters"].items():
        assert r.parameters[k] == v, k
    # What detect --output and --removed write, from the result.
    a = r.annotate(scene["scan"])
    assert np.array_equal(a.points, out.points)
    assert a.fields.keys() == out.fields.keys()
    assert np.array_equal(r.annotate_reference(scene["reference"]).points, gone.points)


def test_pose_as_array_equals_pose_as_text(scene):
    q = [0.0, 0.0, 0.00872653549, 0.999961923]
    r_text = mapdiff.detect("c2c", scene["reference"], scene["scan"], scan_pose=POSE)
    r_list = mapdiff.detect("c2c", scene["reference"], scene["scan"], scan_pose=[0.02, -0.01, 0.0, *q])
    x, y, z, w = q
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = [0.02, -0.01, 0.0]
    r_mat = mapdiff.detect("c2c", scene["reference"], scene["scan"], scan_pose=m)
    assert np.array_equal(r_text.score, r_list.score)
    # The same pose through a matrix built here: equal up to float rounding of the rotation.
    assert np.allclose(r_text.score, r_mat.score, atol=1e-5)
    with pytest.raises(ValueError, match="not a rotation"):
        mapdiff.detect("c2c", scene["reference"], scene["scan"], scan_pose=np.diag([2.0, 1, 1, 1]))


def test_finds_the_planted_changes(scene):
    r = mapdiff.detect("c2c", scene["reference"], scene["scan"])
    truth = scene["scan"].field("change")
    gone_truth = scene["reference"].field("change")
    # Bars below 1: the boxes stand on the floor, and their points within threshold_m of it
    # cannot be told from it.
    assert r.change[truth == 1].mean() > 0.75 and r.change[truth == 0].mean() < 0.02
    assert r.removed[gone_truth == 1].mean() > 0.75 and r.removed[gone_truth == 0].mean() < 0.02


def test_several_references_are_merged_as_the_cli_merges_them(tmp_path, cli, scene):
    ref = scene["reference"]
    n = len(ref) // 2
    a = mapdiff.Cloud(ref.points[:n], {"change": ref.field("change")[:n]})
    b = mapdiff.Cloud(ref.points[n:])
    mapdiff.write_cloud(str(tmp_path / "a.ply"), a)
    mapdiff.write_cloud(str(tmp_path / "b.ply"), b)
    cli("detect", "--method", "c2c", "--reference", tmp_path / "a.ply", "--reference",
        tmp_path / "b.ply", "--scan", scene["scan_file"], "--output", tmp_path / "o.ply",
        "--removed", tmp_path / "g.ply")
    with pytest.warns(UserWarning, match="'change'"):
        r = mapdiff.detect("c2c", [a, b], scene["scan"])
    assert np.array_equal(r.change, mapdiff.read_cloud(str(tmp_path / "o.ply")).field("change"))
    assert np.array_equal(r.removed, mapdiff.read_cloud(str(tmp_path / "g.ply")).field("change"))


def test_saved_model_detects_as_the_reference_does_and_as_the_cli(tmp_path, cli, scene):
    params = {"voxel_size_m": 0.25}
    model = mapdiff.build_model("ndt-sdp", scene["reference"], **params)
    assert model.method == "ndt-sdp" and model.parameters["voxel_size_m"] == 0.25
    path = tmp_path / "ref.ndt"
    model.save(str(path))
    loaded = mapdiff.load_model("ndt-sdp", str(path), **params)
    assert loaded.source == str(path)
    direct = mapdiff.detect("ndt-sdp", scene["reference"], scene["scan"], scan_pose=POSE, **params)
    for m in (model, loaded):
        r = mapdiff.detect("ndt-sdp", None, scene["scan"], model=m, scan_pose=POSE)
        assert np.array_equal(r.change, direct.change)
        assert np.array_equal(r.score, direct.score, equal_nan=True)
        assert np.array_equal(r.removed, direct.removed)
    assert np.array_equal(loaded.detect(scene["scan"], scan_pose=POSE).score, direct.score,
                          equal_nan=True)
    # The CLI reads the file Python wrote and finds the same.
    cli("detect", "--method", "ndt-sdp", "--model", path, "--scan", scene["scan_file"],
        "--scan-pose", POSE, "--set", "voxel_size_m=0.25", "--output", tmp_path / "o.ply")
    assert np.array_equal(mapdiff.read_cloud(str(tmp_path / "o.ply")).field("change"), direct.change)
    # Other grid parameters than the file's: the library's error, naming them.
    with pytest.raises(ValueError, match="voxel_size_m"):
        mapdiff.load_model("ndt-sdp", str(path), voxel_size_m=0.5)
    with pytest.raises(ValueError, match="come with the model"):
        mapdiff.detect("ndt-sdp", None, scene["scan"], model=model, threshold=0.5)
    with pytest.raises(ValueError, match="built by method ndt-sdp"):
        mapdiff.detect("ndt-l2", None, scene["scan"], model=model)


def test_model_file_errors(tmp_path, scene):
    with pytest.raises(ValueError, match="method c2c has no model files"):
        mapdiff.build_model("c2c", scene["reference"]).save(str(tmp_path / "x.model"))
    with pytest.raises(FileNotFoundError, match="missing.ndt"):
        mapdiff.load_model("ndt-sdp", str(tmp_path / "missing.ndt"))
    bad = tmp_path / "bad.ndt"
    bad.write_text("not a model\n")
    with pytest.raises(ValueError, match="bad.ndt"):
        mapdiff.load_model("ndt-sdp", str(bad))


def test_errors_carry_the_cli_messages(tmp_path, cli, scene):
    ref, scan = scene["reference"], scene["scan"]
    base = ["detect", "--reference", scene["reference_file"], "--scan", scene["scan_file"],
            "--output", tmp_path / "o.ply"]
    with pytest.raises(ValueError) as e:
        mapdiff.detect("nope", ref, scan)
    assert str(e.value) == cli_error(*base, "--method", "nope")
    with pytest.raises(ValueError) as e:
        mapdiff.detect("c2c", ref, scan, thresold_m=0.1)
    assert str(e.value) == cli_error(*base, "--method", "c2c", "--set", "thresold_m=0.1")
    with pytest.raises(ValueError) as e:
        mapdiff.detect("c2c", ref, scan, threshold_m="far")
    assert str(e.value) == cli_error(*base, "--method", "c2c", "--set", "threshold_m=far")
    # An empty scan file: the message names the file, as the CLI's does.
    empty = tmp_path / "empty.ply"
    mapdiff.write_cloud(str(empty), mapdiff.Cloud(np.zeros((0, 3))))
    with pytest.raises(ValueError) as e:
        mapdiff.detect("c2c", ref, mapdiff.read_cloud(str(empty)))
    assert str(empty) in str(e.value)
    assert str(e.value) == cli_error("detect", "--method", "c2c", "--reference",
                                     scene["reference_file"], "--scan", empty, "--output",
                                     tmp_path / "o.ply")
    with pytest.raises(ValueError, match="scan: cloud is empty"):
        mapdiff.detect("c2c", ref, mapdiff.Cloud(np.zeros((0, 3))))
    with pytest.raises(ValueError, match="either a reference or a model"):
        mapdiff.detect("c2c", None, scan)
    with pytest.raises(ValueError, match="threshold_m"):
        mapdiff.detect("c2c", ref, scan, threshold_m=[1, 2])
    assert not (tmp_path / "o.ply").exists()


def test_methods_lists_what_the_cli_lists(cli):
    listed = json.loads(cli("methods", "--json").stdout)
    ours = mapdiff.methods()
    assert [m["name"] for m in ours] == [m["name"] for m in listed]
    for mine, theirs in zip(ours, listed):
        assert [p["key"] for p in mine["parameters"]] == [p["key"] for p in theirs["parameters"]]
        for p, q in zip(mine["parameters"], theirs["parameters"]):
            assert str(p["default"]).lower() == q["default"].lower() or \
                float(p["default"]) == float(q["default"]), p["key"]
    flags = {m["name"]: m["model_files"] for m in ours}
    assert flags["ndt-sdp"] and flags["gmm-sdp"] and not flags["c2c"]


def test_the_gil_is_released_while_detecting(scene):
    """While one thread is inside detect, another keeps running Python code."""
    big_ref = mapdiff.Cloud(np.tile(scene["reference"].points, (8, 1)) +
                            np.repeat(np.arange(8), len(scene["reference"]))[:, None] * [5.0, 0, 0])
    big_scan = mapdiff.Cloud(np.tile(scene["scan"].points, (8, 1)) +
                             np.repeat(np.arange(8), len(scene["scan"]))[:, None] * [5.0, 0, 0])
    inside = threading.Event()
    done = threading.Event()

    def work():
        inside.set()
        mapdiff.detect("c2c", big_ref, big_scan, threads=1, exact_scores=True)
        done.set()

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    try:
        t = threading.Thread(target=work)
        t.start()
        inside.wait()
        ticks = 0
        while not done.is_set():
            ticks += 1
        t.join()
    finally:
        sys.setswitchinterval(old)
    # Holding the GIL, the worker would leave this loop a few switch intervals at most.
    print("main-thread ticks while detecting:", ticks)
    assert ticks > 100000, ticks


def test_nan_points_are_kept_unchanged_with_a_warning(scene):
    pts = scene["scan"].points.copy()
    pts[[3, 10]] = np.nan
    with pytest.warns(UserWarning, match="scan: 2 non-finite points kept in place"):
        r = mapdiff.detect("c2c", scene["reference"], mapdiff.Cloud(pts))
    assert len(r.change) == len(pts)
    assert r.change[3] == r.change[10] == 0 and np.isnan(r.score[[3, 10]]).all()
