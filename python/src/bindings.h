// One function per engine, each adding its part of the module (bind_<engine>.cpp).
#pragma once

#include <pybind11/pybind11.h>

namespace chutelab::python {

void BindFrames(pybind11::module_& m);
void BindPiv(pybind11::module_& m);
void BindCalibration(pybind11::module_& m);
void BindPtv(pybind11::module_& m);
void BindDem(pybind11::module_& m);
void BindProducts(pybind11::module_& m);

}  // namespace chutelab::python
