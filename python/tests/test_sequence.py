"""Sequence against `mapdiff sequence` on the same simulated files: every scan's change and
score equal the CLI's per-scan outputs, votes included (ndt-class)."""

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
    flagged = 0
    for path, pose in zip(scans, tum_poses(office / "poses.txt")):
        r = seq.detect(mapdiff.read_cloud(str(path)), pose)
        theirs = mapdiff.read_cloud(str(out / "scans" / path.name))
        assert np.array_equal(r.change, theirs.field("change")), path.name
        assert np.array_equal(r.score, theirs.field("score"), equal_nan=True), path.name
        flagged += r.scan_changed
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
