"""The example script runs end to end, so it cannot rot."""

import os
import pathlib
import subprocess
import sys

EXAMPLES = pathlib.Path(os.environ.get("MAPDIFF_EXAMPLES",
                                       pathlib.Path(__file__).resolve().parents[2] / "examples"))


def test_quickstart_runs_and_prints_its_table():
    r = subprocess.run([sys.executable, str(EXAMPLES / "python_quickstart.py")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    header = next(l for l in lines if l.startswith("method"))
    assert "kappa" in header and "precision" in header
    rows = [l for l in lines if l.split() and l.split()[0] in ("c2c", "ndt-sdp")]
    assert len(rows) == 2, r.stdout
