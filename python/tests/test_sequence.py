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
    theirs = mapdiff.read_cloud(str(out / "change_map.ply"))
    assert np.array_equal(seq.change_map.points, theirs.points)
    assert list(seq.change_map.fields) == list(theirs.fields)
    for name in theirs.fields:
        assert np.array_equal(seq.change_map.field(name), theirs.field(name), equal_nan=True), name
    assert seq.confirmed == [] and seq.last_confirmed == []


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


def floor_and_cube(cube):
    """A 3 m x 3 m floor every 2 cm, and a 0.4 m cube's top and two sides at (1.5, 1.5)."""
    i, j = np.meshgrid(np.arange(150), np.arange(150), indexing="ij")
    pts = [np.c_[0.02 * i.ravel(), 0.02 * j.ravel(), np.zeros(i.size)]]
    if cube:
        a, b = np.meshgrid(np.arange(20), np.arange(20), indexing="ij")
        u, h = 1.3 + 0.02 * a.ravel(), 0.02 * b.ravel()
        pts += [np.c_[u, 1.3 + 0.02 * b.ravel(), np.full(u.size, 0.4)],
                np.c_[u, np.full(u.size, 1.3), h], np.c_[np.full(u.size, 1.3), u, h]]
    return np.vstack(pts).astype(np.float32)


def test_sequence_maps_occupancy_clusters_as_the_cli(tmp_path, cli):
    """occupancy's change mapping: the new cube is confirmed at the third scan (n_overlap 2),
    the confirmations and change map equal `mapdiff sequence`'s, and nothing is confirmed at
    n_overlap 3."""
    (tmp_path / "scans").mkdir()
    mapdiff.write_cloud(str(tmp_path / "ref.ply"), mapdiff.Cloud(floor_and_cube(False)))
    poses = []
    for k in range(3):
        scan = floor_and_cube(True) - np.float32([k, 0, 0])
        mapdiff.write_cloud(str(tmp_path / "scans" / f"s{k}.ply"), mapdiff.Cloud(scan))
        poses.append([k, 0, 0, 0, 0, 0, 1])
    (tmp_path / "poses.txt").write_text(
        "".join(f"{0.1 * k} " + " ".join(map(str, p)) + "\n" for k, p in enumerate(poses)))
    # As the CLI's sequence test: the cube's far faces lie behind its near ones on the same rays.
    params = dict(reference_origin="1.5 1.5 1", ground=False, sigma_azimuth_deg=0.25,
                  sigma_elevation_deg=0.25, veil_filter=False)
    out = tmp_path / "out"
    cli("sequence", "--method", "occupancy", "--reference", tmp_path / "ref.ply", "--scans",
        tmp_path / "scans", "--poses", tmp_path / "poses.txt", "--output", out,
        *[a for k, v in params.items() for a in ("--set", f"{k}={str(v).lower()}")])
    summary = json.loads((out / "summary.json").read_text())
    ref = mapdiff.read_cloud(str(tmp_path / "ref.ply"))
    seq = mapdiff.Sequence("occupancy", ref, **params)
    for k in range(3):
        seq.detect(mapdiff.read_cloud(str(tmp_path / "scans" / f"s{k}.ply")), poses[k])
        assert bool(seq.last_confirmed) == (k == 2), seq.last_confirmed
    assert seq.last_confirmed[0].startswith("scan 2: appearing change confirmed (support")
    ours = seq.confirmed
    assert len(ours) == len(summary["changes"]["confirmed"]) >= 1
    for a, b in zip(ours, summary["changes"]["confirmed"]):
        assert a["id"] == b["id"] and a["direction"] == b["direction"] == "appearing"
        assert a["status"] == b["status"] and a["points"] == b["points"]
        assert np.allclose(a["box_min"], b["box_min"]) and np.allclose(a["box_max"], b["box_max"])
    theirs = mapdiff.read_cloud(str(out / "change_map.ply"))
    assert np.array_equal(seq.change_map.points, theirs.points)
    assert np.array_equal(seq.change_map.field("scan"), theirs.field("scan"))
    assert np.all(np.abs(seq.change_map.points[:, :2] - 1.5) < 0.25)

    three = mapdiff.Sequence("occupancy", ref, n_overlap=3, **params)
    for k in range(3):
        three.detect(mapdiff.read_cloud(str(tmp_path / "scans" / f"s{k}.ply")), poses[k])
    assert three.confirmed == [] and len(three.change_map.points) == 0
    with pytest.raises(ValueError, match="change_map: n_overlap must be at least 1"):
        mapdiff.Sequence("c2c", ref, n_overlap=0)
    with pytest.raises(ValueError, match=r"change_map: max_seen_in_place must be in \[0, 1\]"):
        mapdiff.Sequence("occupancy", ref, seen_in_place=1.5, **params)


def wall_and_plate():
    """tests/wall_plate_test_util.hpp's scene: a 2 m x 2 m wall at x = 3 m every 2 cm seen from
    the origin, and the same with a plate at x = 2 m in front of part of it (the beams it covers
    end on it). One point per beam, the same order in both."""
    y, z = np.meshgrid(np.arange(-1.0, 1.0 + 1e-6, 0.02), np.arange(-1.0, 1.0 + 1e-6, 0.02),
                       indexing="ij")
    wall = np.c_[np.full(y.size, 3.0), y.ravel(), z.ravel()].astype(np.float32)
    on_plate = wall * np.float32(2.0 / 3.0)
    inside = ((on_plate[:, 1] >= 0.3) & (on_plate[:, 1] <= 0.6) & (on_plate[:, 2] >= 0.3)
              & (on_plate[:, 2] <= 0.6))
    with_plate = np.where(inside[:, None], on_plate, wall)
    return with_plate, wall


def test_sequence_seen_in_place_maps_as_the_cli(tmp_path, cli):
    """seen_in_place has the effect of `sequence --seen-in-place`: the plate, seen in place by
    scan 0 and gone in scans 1 to 3, is confirmed at scan 3 with presence off (1), never with 0.5;
    confirmations, their scans and the change map equal the CLI's at both."""
    with_plate, without = wall_and_plate()
    (tmp_path / "scans").mkdir()
    mapdiff.write_cloud(str(tmp_path / "ref.ply"), mapdiff.Cloud(with_plate))
    scans = [with_plate, without, without, without]
    for k, s in enumerate(scans):
        mapdiff.write_cloud(str(tmp_path / "scans" / f"s{k}.ply"), mapdiff.Cloud(s))
    (tmp_path / "poses.txt").write_text("".join(f"{k} 0 0 0 0 0 0 1\n" for k in range(4)))
    params = dict(reference_origin="0 0 0", ground=False, veil_filter=False, classifier="none",
                  sigma_azimuth_deg=0.25, sigma_elevation_deg=0.25)
    ref = mapdiff.read_cloud(str(tmp_path / "ref.ply"))
    for seen in (1.0, 0.5):
        out = tmp_path / f"out{seen}"
        cli("sequence", "--method", "occupancy", "--reference", tmp_path / "ref.ply", "--scans",
            tmp_path / "scans", "--poses", tmp_path / "poses.txt", "--output", out,
            "--seen-in-place", seen,
            *[a for k, v in params.items() for a in ("--set", f"{k}={str(v).lower()}")])
        seq = mapdiff.Sequence("occupancy", ref, seen_in_place=seen, **params)
        lines = []
        for k in range(4):
            seq.detect(mapdiff.read_cloud(str(tmp_path / "scans" / f"s{k}.ply")),
                       [0, 0, 0, 0, 0, 0, 1])
            lines += seq.last_confirmed
        assert "".join(f"{x}\n" for x in lines) == (out / "changes.log").read_text()
        summary = json.loads((out / "summary.json").read_text())
        assert [c["id"] for c in seq.confirmed] == [c["id"] for c in
                                                    summary["changes"]["confirmed"]]
        theirs = mapdiff.read_cloud(str(out / "change_map.ply"))
        assert np.array_equal(seq.change_map.points, theirs.points)
        if seen == 1.0:
            assert lines and all(x.startswith("scan 3: disappearing change confirmed")
                                 for x in lines), lines
            assert np.all(np.abs(seq.change_map.points[:, 0] - 2.0) < 0.05)  # on the plate
        else:
            assert lines == [] and len(seq.change_map.points) == 0
    with pytest.raises(ValueError, match="change_map: retire_after_scans must be >= 0"):
        mapdiff.Sequence("occupancy", ref, retire_after=-1, **params)
