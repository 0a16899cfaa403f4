// Reading and writing NumPy .npy arrays (format versions 1.0 and 2.0).
//
// Model files keep their tensors as .npy so researchers can produce and
// inspect them with NumPy. Only what model files need is supported:
// little-endian float32 ('<f4') and float64 ('<f8'), C order, any rank.
// Written here because Debian 12 packages no C++ .npy library; the format is
// a short header plus raw data (numpy.org/doc/stable/reference/generated/
// numpy.lib.format.html).
#ifndef RUBI_MODELS_COMMON_NPY_H_
#define RUBI_MODELS_COMMON_NPY_H_

#include <cstdint>
#include <filesystem>
#include <vector>

#include "absl/status/statusor.h"

namespace rubi {

struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<double> data;  // converted to double, C order

  int64_t size() const;
};

// Errors name the file: NotFound when missing, DataLoss when truncated or
// corrupt, InvalidArgument for an unsupported dtype or Fortran order.
absl::StatusOr<NpyArray> ReadNpy(const std::filesystem::path& path);

enum class NpyDtype { kFloat32, kFloat64 };
absl::Status WriteNpy(const std::filesystem::path& path, const NpyArray& array,
                      NpyDtype dtype = NpyDtype::kFloat32);

}  // namespace rubi

#endif  // RUBI_MODELS_COMMON_NPY_H_
