"""Clouds in and out: numpy round trips through every writable format, the CLI reading what
Python wrote, and errors that name the file with the CLI's words."""

import json

import numpy as np
import pytest

import mapdiff
from conftest import cli_error


def sample_cloud():
    rng = np.random.default_rng(3)
    # UTM-size coordinates: kept to the millimetre only through the origin offset.
    pts = np.array([637000.0, 4851000.0, 120.0]) + rng.uniform(0, 50, (500, 3))
    fields = {
        "intensity": rng.integers(0, 65535, 500).astype(np.uint16),
        "time": rng.uniform(0, 1, 500),
        "score": rng.normal(size=500).astype(np.float32),
        "ring": rng.integers(-5, 5, 500).astype(np.int8),
    }
    return mapdiff.Cloud(pts, fields)


def test_large_coordinates_get_an_origin_and_keep_millimetres():
    c = sample_cloud()
    assert c.origin[0] != 0 and c.origin[1] != 0 and c.origin[2] == 0
    pts = np.array([637000.0, 4851000.0, 120.0]) + np.random.default_rng(3).uniform(0, 50, (500, 3))
    assert np.max(np.abs(c.points - pts)) < 1e-5
    assert np.array_equal(c.points, c.origin + c.local_points.astype(np.float64))


@pytest.mark.parametrize("ext", ["ply", "pcd", "xyz"])
def test_round_trip_is_exact(tmp_path, ext):
    c = sample_cloud()
    path = str(tmp_path / f"c.{ext}")
    mapdiff.write_cloud(path, c)
    back = mapdiff.read_cloud(path)
    assert back.source == path
    assert len(back) == len(c)
    assert np.array_equal(back.points, c.points)
    got = back.fields
    for name, values in c.fields.items():
        assert name in got, name
        if ext == "xyz":  # text keeps values, not types: it reads them as float32
            values = values.astype(got[name].dtype)
        assert got[name].dtype == values.dtype, name
        assert np.array_equal(got[name], values), name


def test_ascii_and_compressed_encodings(tmp_path):
    c = sample_cloud()
    for enc, ext in [("ascii", "ply"), ("binary_big_endian", "ply"), ("binary_compressed", "pcd")]:
        path = str(tmp_path / f"c_{enc}.{ext}")
        mapdiff.write_cloud(path, c, encoding=enc)
        assert np.array_equal(mapdiff.read_cloud(path).points, c.points), enc


def test_cli_reads_what_python_wrote(tmp_path, cli):
    c = sample_cloud()
    path = tmp_path / "c.pcd"
    mapdiff.write_cloud(str(path), c)
    out = cli("info", path).stdout
    assert "500" in out
    for name in ("intensity", "time", "score", "ring"):
        assert name in out


def test_fields_edit_and_validate():
    c = mapdiff.Cloud(np.zeros((4, 3)))
    c.set_field("flag", np.array([True, False, True, True]))
    assert c.field("flag").dtype == np.uint8
    assert list(c.field("flag")) == [1, 0, 1, 1]
    with pytest.raises(ValueError, match="4 points"):
        c.set_field("short", np.zeros(3))
    with pytest.raises(ValueError, match="not supported"):
        c.set_field("half", np.zeros(4, dtype=np.float16))
    with pytest.raises(ValueError, match="field 'flag' has 4 values"):
        c.points = np.zeros((5, 3))
    with pytest.raises(KeyError):
        c.field("absent")
    c.remove_field("flag")
    assert c.fields == {}
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        mapdiff.Cloud(np.zeros((4, 2)))


def test_sensor_pose_round_trips_through_pcd(tmp_path):
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 0.5]
    c = mapdiff.Cloud(np.random.default_rng(0).uniform(0, 1, (10, 3)), sensor_pose=pose)
    mapdiff.write_cloud(str(tmp_path / "v.pcd"), c)
    back = mapdiff.read_cloud(str(tmp_path / "v.pcd"))
    assert np.allclose(back.sensor_pose, pose)


def test_missing_file_raises_file_not_found_with_the_cli_message(tmp_path, cli):
    missing = tmp_path / "nope.ply"
    with pytest.raises(FileNotFoundError) as e:
        mapdiff.read_cloud(str(missing))
    assert str(missing) in str(e.value)
    assert str(e.value) == cli_error("info", missing)


def test_malformed_file_raises_value_error_with_the_cli_message(tmp_path, cli):
    bad = tmp_path / "bad.ply"
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n")
    with pytest.raises(ValueError) as e:
        mapdiff.read_cloud(str(bad))
    assert str(bad) in str(e.value)
    assert str(e.value) == cli_error("info", bad)


def test_write_errors(tmp_path):
    c = sample_cloud()
    with pytest.raises(OSError, match="no_such_dir"):
        mapdiff.write_cloud(str(tmp_path / "no_such_dir" / "c.ply"), c)
    with pytest.raises(ValueError, match="c.unknown"):
        mapdiff.write_cloud(str(tmp_path / "c.unknown"), c)
    with pytest.raises(ValueError, match="encoding"):
        mapdiff.write_cloud(str(tmp_path / "c.ply"), c, encoding="zip")
    assert not (tmp_path / "c.ply").exists()
