"""mapdiff: find what changed between a 3D reference map and new 3D scans.

The C++ library (the same code as the `mapdiff` command) with numpy in and out:

    import mapdiff
    ref = mapdiff.read_cloud("reference.ply")
    scan = mapdiff.read_cloud("scan.ply")
    r = mapdiff.detect("c2c", ref, scan, threshold_m=0.05)
    r.change, r.score              # per scan point
    r.removed, r.removed_indices   # per reference point
    mapdiff.write_cloud("changes.ply", r.annotate(scan))

See README.md, section "Python".
"""

from ._core import (  # noqa: F401
    Alignment,
    Cloud,
    Model,
    Result,
    Sequence,
    __version__,
    align,
    align_parameters,
    build_model,
    detect,
    evaluate,
    load_model,
    methods,
    read_cloud,
    scenarios,
    simulate,
    write_cloud,
)
