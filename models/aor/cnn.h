// A small convolutional image network, inference only, on Eigen: what rubid
// needs to serve DAOR's observation network (chapter 5) without a training
// library. rubi-train-daor (models/daor, libtorch) trains it and writes it
// with SaveConvNet; the serving side reads it with ParseConvNet.
//
// The network reads one image as a [channels, height, width] float tensor
// (the caller crops, resizes and scales it; ConvNet::input says how) and
// applies its layers in order:
//   conv     weight [out, in, k, k], bias [out], stride, padding (zeros),
//            activation relu | linear  (PyTorch's Conv2d, cross-correlation)
//   maxpool  size s: s x s windows, stride s, remainders dropped (PyTorch's
//            MaxPool2d(s))
//   dense    weight [out, in], bias [out], activation relu | linear; the first
//            dense layer flattens its input in C, H, W order (torch.flatten)
// The output is the last layer's vector (logits). JSON form, inside the
// `network` object of observation_classifier.json (docs/object-model-format.md
// "DAOR observation network"):
//   {"input": {"channels": 1, "height": 64, "width": 64},
//    "layers": [{"type": "conv", "weight": "f.npy", "bias": "g.npy", "stride": 2,
//                "padding": 2, "activation": "relu"},
//               {"type": "maxpool", "size": 2}, ...,
//               {"type": "dense", "weight": ..., "bias": ..., "activation": "linear"}]}
// ParseConvNet checks that every layer's input matches what the layer before
// produces (channels, flattened length), that the output has `outputs`
// entries, that every value is finite, and the size limits below; errors are
// InvalidArgument naming the file and the key (`network.layers[2].weight`),
// NotFound / DataLoss (from ReadNpy) naming a missing or truncated array file.
// A ConvNet is immutable after parsing; Forward is safe from any thread.
#ifndef RUBI_MODELS_AOR_CNN_H_
#define RUBI_MODELS_AOR_CNN_H_

#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "nlohmann/json.hpp"

namespace rubi::aor {

// Limits a model file cannot exceed (a model directory is trusted less than
// code: a typo must not make rubid allocate gigabytes).
inline constexpr int kCnnMaxSide = 256;
inline constexpr int kCnnMaxChannels = 512;
inline constexpr int kCnnMaxLayers = 32;
inline constexpr int kCnnMaxKernel = 15;
inline constexpr int64_t kCnnMaxParameters = 16 << 20;

struct CnnLayer {
  enum class Type { kConv, kMaxPool, kDense };
  Type type = Type::kConv;
  bool relu = false;
  int stride = 1, padding = 0, kernel = 1;  // conv
  int pool = 2;                             // maxpool
  // conv: [out, in * k * k] (row-major flattening of [out, in, k, k]);
  // dense: [out, in].
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> weight;
  Eigen::VectorXf bias;
};

struct CnnShape {
  int channels = 0, height = 0, width = 0;
  int64_t size() const { return static_cast<int64_t>(channels) * height * width; }
};

struct ConvNet {
  CnnShape input;
  std::vector<CnnLayer> layers;

  // `x` is [channels, height, width] in C order, input.size() floats.
  // InvalidArgument for a wrong length.
  absl::StatusOr<Eigen::VectorXf> Forward(std::span<const float> x) const;
  // Output length (the last layer's `out`), 0 for an empty net.
  int outputs() const;
  // Shape check of the whole chain; the message names `where` (a file) and
  // the layer key. Used by ParseConvNet and SaveConvNet.
  absl::Status Validate(const std::string& where, int outputs) const;
};

// `j` is the `network` object; arrays are read from `dir`; `file` names the
// JSON file in messages; `outputs` is the required output length (labels).
absl::StatusOr<ConvNet> ParseConvNet(const nlohmann::json& j, const std::filesystem::path& dir,
                                     const std::string& file, int outputs);

// Writes the arrays as <prefix>l<i>_weight.npy / _bias.npy into `dir` and
// returns the `network` object naming them.
absl::StatusOr<nlohmann::json> SaveConvNet(const ConvNet& net, const std::filesystem::path& dir,
                                           const std::string& prefix);

}  // namespace rubi::aor

#endif  // RUBI_MODELS_AOR_CNN_H_
