// mapdiff._core: the library for Python (DESIGN.md: a thin layer that parses, calls, converts).

#include "bindings.hpp"

PYBIND11_MODULE(_core, m) {
    m.doc() = "mapdiff: find what changed between a 3D reference map and new scans";
    m.attr("__version__") = MAPDIFF_VERSION;
    mapdiff::python::bind_cloud(m);
    mapdiff::python::bind_detect(m);
    mapdiff::python::bind_tools(m);
}
