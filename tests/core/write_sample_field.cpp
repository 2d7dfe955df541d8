// Writes a small PIV-like field through core's HDF5 helpers, for check_h5py.py.
#include <vector>

#include "chutelab/core/hdf5.h"

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  auto file = chutelab::H5File::Create(argv[1]);
  std::vector<double> x = {8, 24, 40}, y = {8, 24};
  std::vector<float> u(2 * 3 * 2);
  for (std::size_t i = 0; i < u.size(); ++i) u[i] = 0.5f * static_cast<float>(i);
  file.Write("x", x);
  file.Write("y", y);
  file.Write("pair", std::vector<std::int32_t>{0, 1});
  file.Write("u", u, {2, 2, 3});
  file.AttachScale("u", 0, "pair");
  file.AttachScale("u", 1, "y");
  file.AttachScale("u", 2, "x");
  file.SetAttribute("/", "dt", 0.001);
  chutelab::WriteProvenance(file, {"test_field", "a: 1\n", {"in.png"}});
  return 0;
}
