// Loader for TensorFlow.js weight manifests (the *-weights_manifest.json + .bin shard format the
// npm package @vladmandic/face-api ships its pretrained nets in).
//
// Contract:
// - The manifest is a top-level JSON array of groups {"paths": [shard...], "weights": [{"name",
//   "shape", "dtype", "quantization"?}]}. A group's shards are concatenated in order and its
//   tensors are packed back to back in manifest order, without alignment.
// - Supported encodings: float32, int32 (converted to float), and quantised uint8 / uint16
//   (value = q * scale + min) and float16 ("quantization": {"dtype": "float16"}). Everything is
//   returned as float32 values in the manifest's (TensorFlow, row-major) layout.
// - The bytes the tensors need must add up to the shard bytes exactly; anything else means a
//   corrupt or mismatched download and is reported as DataLoss.
// - Every error names the file and, where there is one, the tensor.
#ifndef RUBI_MODELS_FACES_TFJS_WEIGHTS_H_
#define RUBI_MODELS_FACES_TFJS_WEIGHTS_H_

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace rubi::faces {

struct TfjsTensor {
  std::vector<int> shape;     // TensorFlow order, e.g. conv filters [kh, kw, in, out]
  std::vector<float> values;  // row-major, product(shape) values (1 for a scalar)
};

class TfjsWeights {
 public:
  // Reads `manifest` and the shards it names (relative to the manifest's directory).
  static absl::StatusOr<TfjsWeights> Load(const std::filesystem::path& manifest);

  // The tensor called `name`. NotFound if absent; InvalidArgument if `expected_shape` is not
  // empty and differs from the tensor's shape (a -1 entry matches any extent).
  absl::StatusOr<const TfjsTensor*> Get(std::string_view name,
                                        const std::vector<int>& expected_shape = {}) const;

  const std::string& manifest_path() const { return manifest_path_; }
  const std::map<std::string, TfjsTensor, std::less<>>& tensors() const { return tensors_; }

 private:
  std::string manifest_path_;
  std::map<std::string, TfjsTensor, std::less<>> tensors_;
};

// "[3, 3, 32, 64]" - for messages.
std::string ShapeString(const std::vector<int>& shape);

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_TFJS_WEIGHTS_H_
