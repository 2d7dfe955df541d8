// Checks shared by the product readers (dem::ReadRunFields, piv::ReadField, ptv::ReadBedHeight,
// ...): each turns a wrong or broken dataset into an InputError naming the file and the dataset.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "chutelab/core/hdf5.h"

namespace chutelab {

// A float32 or float64 dataset as doubles.
std::vector<double> ReadDoubles(const H5File& file, const std::string& name);

// InputError "<path>: dataset <name> missing<why>" for the first absent one.
void RequireDatasets(const H5File& file, const std::vector<std::string>& names,
                     const std::string& why = "");

void CheckIncreasing(const std::vector<double>& a, const std::string& path,
                     const std::string& name);

// A NaN or infinity where the product says the value is valid (all, without a mask) is a broken
// product, never a number to compute with.
void CheckFinite(const std::vector<double>& values, const std::vector<std::uint8_t>* valid,
                 const std::string& path, const std::string& name);

// A 2-D dataset of shape [rows, cols].
void CheckShape(const H5File& file, const std::string& name, std::size_t rows, std::size_t cols);

// The product kind in the root attribute `kind`, "" if none.
std::string ProductKind(const H5File& file);

}  // namespace chutelab
