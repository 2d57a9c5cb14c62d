"""Sequence against `mapdiff sequence` on the same simulated files: every scan's change and
score equal the CLI's per-scan outputs, votes included (ndt-class)."""

import json

import numpy as np
import pytest

import mapdiff


@pytest.fixture(scope="module")
def office(tmp_path_factory, cli):
    d = tmp_path_factory.mktemp("seq") / "office"
    cli("simulate", "--scenario", "office", "--seed", 2, "--set", "sweep_period_s=0.5",
        "--output", d)
    return d


def tum_poses(path):
    return [[float(v) for v in line.split()[1:8]] for line in path.read_text().splitlines()
            if line.strip() and not line.startswith("#")]


@pytest.mark.parametrize("method", ["ndt-class", "c2c"])
def test_sequence_equals_the_cli(tmp_path, cli, office, method):
    out = tmp_path / "out"
    cli("sequence", "--method", method, "--reference", office / "reference.ply",
        "--scans", office / "scans", "--poses", office / "poses.txt", "--output", out)
    seq = mapdiff.Sequence(method, mapdiff.read_cloud(str(office / "reference.ply")))
    assert seq.voting == (method == "ndt-class")
    scans = sorted((office / "scans").glob("*.ply"))
    summary = json.loads((out / "summary.json").read_text())
    flagged = 0
    for k, (path, pose) in enumerate(zip(scans, tum_poses(office / "poses.txt"))):
        r = seq.detect(mapdiff.read_cloud(str(path)), pose)
        theirs = mapdiff.read_cloud(str(out / "scans" / path.name))
        assert np.array_equal(r.change, theirs.field("change")), path.name
        assert np.array_equal(r.score, theirs.field("score"), equal_nan=True), path.name
        assert r.reference_changed == summary["scans"][k]["reference_changed"], path.name
        # Both sides: on these sparse scans ndt-class's votes leave the scan side empty (its
        # containment rule unflags the cylinder's last 13 points), the gone side is not.
        flagged += r.scan_changed + r.reference_changed
    assert seq.scans == len(scans) == 3
    assert flagged > 0


def test_sequence_errors(office):
    ref = mapdiff.read_cloud(str(office / "reference.ply"))
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        mapdiff.Sequence("nope", ref)
    seq = mapdiff.Sequence("c2c", ref)
    with pytest.raises(ValueError, match="scan: cloud is empty"):
        seq.detect(mapdiff.Cloud(np.zeros((0, 3))))
    assert seq.scans == 0


def test_sequence_align_equals_the_cli(tmp_path, cli, office):
    """Sequence(align='icp') against `sequence --align icp`: the same poses used, the same
    change flags, and each used pose near the true one (the given poses are 7 cm off)."""
    out = tmp_path / "out"
    cli("sequence", "--method", "c2c", "--reference", office / "reference.ply", "--scans",
        office / "scans", "--poses", office / "poses.txt", "--output", out, "--align", "icp")
    summary = json.loads((out / "summary.json").read_text())
    seq = mapdiff.Sequence("c2c", mapdiff.read_cloud(str(office / "reference.ply")), align="icp")
    scans = sorted((office / "scans").glob("*.ply"))
    truth = tum_poses(office / "poses_true.txt")
    for k, (path, pose) in enumerate(zip(scans, tum_poses(office / "poses.txt"))):
        r = seq.detect(mapdiff.read_cloud(str(path)), pose)
        a = seq.alignment
        assert a["used"] and a["converged"], a["message"]
        assert np.allclose(a["pose"][:3, 3], summary["scans"][k]["pose_used"][:3], atol=1e-9)
        assert np.linalg.norm(a["pose"][:3, 3] - np.array(truth[k][:3])) < 0.02
        theirs = mapdiff.read_cloud(str(out / "scans" / path.name))
        assert np.array_equal(r.change, theirs.field("change")), path.name
    assert seq.alignment_counts == {"converged": 3, "degenerate_used": 0, "fell_back": 0}


def test_sequence_align_errors(office):
    ref = mapdiff.read_cloud(str(office / "reference.ply"))
    with pytest.raises(ValueError, match="unknown alignment method 'sgd'"):
        mapdiff.Sequence("c2c", ref, align="sgd")
    with pytest.raises(ValueError, match="need align="):
        mapdiff.Sequence("c2c", ref, align_chain=True)
    with pytest.raises(ValueError, match="voxel"):
        mapdiff.Sequence("c2c", ref, align="icp", align_params={"voxel": 0.1})
    assert mapdiff.Sequence("c2c", ref).alignment is None
