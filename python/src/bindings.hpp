#pragma once
// One function per file of the module, each adding its part.

#include <pybind11/pybind11.h>

namespace mapdiff::python {

void bind_cloud(pybind11::module_& m);   // cloud.cpp: Cloud, read_cloud, write_cloud
void bind_detect(pybind11::module_& m);  // detect.cpp: methods, detect, Model, Result
void bind_tools(pybind11::module_& m);   // tools.cpp: align, evaluate, simulate

}  // namespace mapdiff::python
