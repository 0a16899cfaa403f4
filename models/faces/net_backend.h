// Internal to rubi_faces: runs a NetDef (dnn_graph.h) on one of two inference libraries.
//
//   kXnnpack (default): Debian's XNNPACK, the operator library tfjs-backend-wasm itself is built
//   on,
//     here with the host's native SIMD (AVX2 / AVX-512) micro-kernels. NHWC internally.
//   kOpenCv: OpenCV 4.6's dnn module (the first implementation; kept as a cross-check and for
//     builds that need no extra library at run time). NCHW internally.
// Both compute the same float32 function; tests/unit/faceapi_agreement_test.cc holds each to the
// face-api reference, and tests/unit/faces_backend_test.cc holds them to each other.
//
// Contract of CompiledNet:
//   - Compile copies what it needs from the NetDef; the NetDef may be dropped afterwards.
//   - Run takes the preprocessed image: CV_32FC3, HWC, RGB, values in [0, 255], of exactly the
//     NetDef's input size, and normalises it as (value - mean[channel]) / divisor.
//   - Run returns each requested output as a dense float cv::Mat of shape [1, c, h, w] (NCHW,
//     whatever the backend's own layout), owned by the caller.
//   - RunBatch runs several images; one result per image, in order.
//   - A CompiledNet is not thread-safe: one caller at a time (the nets hold a mutex). One Run uses
//     one thread with kXnnpack; with kOpenCv, OpenCV's global cv::setNumThreads setting.
// Errors: Compile fails with InvalidArgument (an op the backend cannot express) or Internal (the
// library refused a layer, with its message); Run fails with InvalidArgument (wrong input size or
// type) or Internal (the library failed).
#ifndef RUBI_MODELS_FACES_NET_BACKEND_H_
#define RUBI_MODELS_FACES_NET_BACKEND_H_

#include <array>
#include <memory>
#include <opencv2/core.hpp>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "models/faces/dnn_graph.h"

namespace rubi::faces {

enum class NetBackend { kXnnpack, kOpenCv };

std::string_view NetBackendName(NetBackend b);  // "xnnpack" | "opencv"
absl::StatusOr<NetBackend> ParseNetBackend(std::string_view name);

namespace internal {

struct InputNorm {
  std::array<float, 3> mean{};
  float divisor = 1.0f;
};

// The most images one RunBatch call puts through the net at once (longer lists run in chunks).
inline constexpr int kMaxBatch = 4;

class CompiledNet {
 public:
  virtual ~CompiledNet() = default;
  virtual absl::StatusOr<std::vector<cv::Mat>> Run(const cv::Mat& rgb, const InputNorm& norm) = 0;
  // Run on every image of `images`, result[i] being Run(images[i]) (up to rounding: a batched
  // convolution may sum in another order). kXnnpack runs up to kMaxBatch images as one batch
  // (a runtime per batch size, built on first use); the default runs them one by one.
  virtual absl::StatusOr<std::vector<std::vector<cv::Mat>>> RunBatch(
      const std::vector<cv::Mat>& images, const InputNorm& norm) {
    std::vector<std::vector<cv::Mat>> out;
    out.reserve(images.size());
    for (const cv::Mat& m : images) {
      auto r = Run(m, norm);
      if (!r.ok()) return r.status();
      out.push_back(std::move(*r));
    }
    return out;
  }
};

absl::StatusOr<std::unique_ptr<CompiledNet>> CompileNet(const NetDef& def,
                                                        const std::vector<Node>& outputs,
                                                        NetBackend backend);

// Per-backend entry points (net_opencv.cc, net_xnnpack.cc); CompileNet dispatches to them.
absl::StatusOr<std::unique_ptr<CompiledNet>> CompileOpenCv(const NetDef& def,
                                                           const std::vector<Node>& outputs);
absl::StatusOr<std::unique_ptr<CompiledNet>> CompileXnnpack(const NetDef& def,
                                                            const std::vector<Node>& outputs);

// InvalidArgument unless `rgb` is CV_32FC3 of the size of `input` (a NetDef's ops[0]).
absl::Status CheckNetInput(const Op& input, const cv::Mat& rgb);

}  // namespace internal
}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_NET_BACKEND_H_
