// Time averaging of PIV fields over a sequence: mean, standard deviation and the count of valid
// samples per node.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "chutelab/piv/piv.h"

namespace chutelab::piv {

struct FieldAverage {
  int nx = 0, ny = 0;
  std::vector<float> mean_u, mean_v;  // px per pair; 0 where count == 0
  std::vector<float> std_u, std_v;    // sample standard deviation (n - 1); 0 where count < 2
  std::vector<std::int32_t> count;    // samples that entered the average
};

// Accumulates fields of one grid (Welford's update in double). Only kValid samples count unless
// `include_replaced`; kInvalid never does.
class FieldAccumulator {
 public:
  explicit FieldAccumulator(bool include_replaced = false) : include_replaced_(include_replaced) {}
  // Throws InputError if `field` is on another grid than the first one added.
  void Add(const PivField& field);
  std::size_t fields() const { return fields_; }
  FieldAverage Result() const;

 private:
  bool include_replaced_;
  std::size_t fields_ = 0;
  int nx_ = 0, ny_ = 0;
  std::vector<double> mean_u_, mean_v_, m2_u_, m2_v_;
  std::vector<std::int32_t> count_;
};

// An ensemble's field as the time average of its `pairs`: the mean is the field itself, the
// standard deviations 0, the count `pairs` where the field is valid.
FieldAverage EnsembleAverage(const PivField& field, std::size_t pairs);

// `average`'s mean as a field on `grid`'s nodes, kInvalid where nothing was averaged.
PivField MeanField(const PivField& grid, const FieldAverage& average);

}  // namespace chutelab::piv
