"""mapdiff from Python, notebook style: simulate a scene, detect with two methods, score both.

Run after the README's build:
    PYTHONPATH=build/python /usr/bin/python3 examples/python_quickstart.py
(or plain /usr/bin/python3 after `cmake --install build`).
"""

import numpy as np

import mapdiff

# %% A simulated office: a reference map, three LiDAR scans with estimated poses, exact truth.
sim = mapdiff.simulate("office", seed=1, sweep_period_s=0.5)
reference = sim["reference"]
scan, pose = sim["scans"][0], sim["poses"][0]
print(f"reference {len(reference)} points, scan {len(scan)} points, "
      f"{len(sim['objects'])} objects: " + ", ".join(o["name"] for o in sim["objects"]))

# %% The estimated pose carries localisation error: refine it against the reference first.
aligned = mapdiff.align(reference, scan, pose, method="icp")
print(f"icp: converged {aligned.converged}, fitness {aligned.fitness:.3f}")
if aligned.converged:
    pose = aligned.pose

# %% Detect with two methods and score the new points against the scan's truth.
rows = []
for method, params in [("c2c", {"threshold_m": 0.10}), ("ndt-sdp", {})]:
    result = mapdiff.detect(method, reference, scan, scan_pose=pose, **params)
    new = mapdiff.evaluate(result.change, scan.field("change"),
                           valid=np.isfinite(scan.points).all(axis=1))
    rows.append((method, new, result.scan_changed, result.timings_ms["total"]))

# %% The table.
print(f"{'method':<10}{'kappa':>8}{'precision':>11}{'recall':>8}{'f1':>8}{'flagged':>9}{'ms':>8}")
for method, new, flagged, ms in rows:
    print(f"{method:<10}{new['kappa']:>8.3f}{new['precision']:>11.3f}{new['recall']:>8.3f}"
          f"{new['f1']:>8.3f}{flagged:>9}{ms:>8.0f}")
