// TinyFaceDetector: the package's Tiny-YOLOv2 variant with depthwise-separable convs
// (filter sizes 16..512, 7 conv layers) and its YOLO box decoding + NMS.
#include <algorithm>
#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "models/faces/dnn_graph.h"
#include "models/faces/faceapi_nets.h"
#include "models/faces/preprocess.h"
#include "models/faces/tfjs_weights.h"

namespace rubi::faces {
namespace {

using internal::GraphBuilder;
using internal::Node;
using internal::Pad;

constexpr std::array<float, 3> kTinyMeanRgb = {117.001f, 114.697f, 97.404f};
constexpr int kNumAnchors = 5;
constexpr int kBoxEncoding = 5;  // x, y, w, h, objectness (one class: no class scores)
// The package's leaky(): relu(x - 0.1x) + 0.1x, i.e. a leaky ReLU of slope 0.1.
constexpr float kLeakySlope = 0.10000000149011612f;

float Sigmoid(float v) { return 1.0f / (1.0f + std::exp(-v)); }

float Iou(const cv::Rect2f& a, const cv::Rect2f& b) {
  const float w = std::max(0.0f, std::min(a.x + a.width, b.x + b.width) - std::max(a.x, b.x));
  const float h = std::max(0.0f, std::min(a.y + a.height, b.y + b.height) - std::max(a.y, b.y));
  const float inter = w * h;
  return inter / (a.area() + b.area() - inter);
}

}  // namespace

absl::StatusOr<std::unique_ptr<TinyFaceDetector>> TinyFaceDetector::Create(
    const std::filesystem::path& model_dir, const Options& options) {
  if (options.input_size < 128 || options.input_size > 608 || options.input_size % 32 != 0) {
    return absl::InvalidArgumentError(absl::StrCat("tiny face detector input_size ",
                                                   options.input_size,
                                                   " must be a multiple of 32 in [128, 608]"));
  }
  if (!(options.score_threshold > 0.0f && options.score_threshold < 1.0f)) {
    return absl::InvalidArgumentError(absl::StrCat("tiny face detector score_threshold ",
                                                   options.score_threshold, " must be in (0, 1)"));
  }
  const std::filesystem::path manifest =
      model_dir / "tiny_face_detector_model-weights_manifest.json";
  auto weights = TfjsWeights::Load(manifest);
  if (!weights.ok()) return weights.status();
  std::unique_ptr<TinyFaceDetector> n(new TinyFaceDetector());
  n->options_ = options;
  GraphBuilder g(*weights, 3, options.input_size, options.input_size);
  Node x = g.Leaky(g.Conv(g.input(), "conv0/filters", g.Vec("conv0/bias", -1), 1, Pad::kValid),
                   kLeakySlope);
  for (int i = 1; i <= 5; ++i) {
    x = g.MaxPool(x, 2, 2, Pad::kSame);
    const std::string p = absl::StrCat("conv", i);
    x = g.Depthwise(x, p + "/depthwise_filter", 1, Pad::kSame);
    x = g.Leaky(g.Conv(x, p + "/pointwise_filter", g.Vec(p + "/bias", -1), 1, Pad::kSame),
                kLeakySlope);
  }
  x = g.MaxPool(x, 2, 1, Pad::kSame);
  x = g.Conv(x, "conv8/filters", g.Vec("conv8/bias", -1), 1, Pad::kValid);
  if (!g.status().ok()) return g.status();
  if (x.c != kNumAnchors * kBoxEncoding) {
    return absl::InvalidArgumentError(
        absl::StrCat(manifest.string(), ": output has ", x.c, " channels, expected 25"));
  }
  auto net = internal::CompileNet(g.Take(), {x}, options.backend);
  if (!net.ok()) return net.status();
  n->net_ = std::move(*net);
  return n;
}

absl::StatusOr<cv::Mat> TinyFaceDetector::Forward(const cv::Mat& rgb) {
  std::lock_guard<std::mutex> lock(mu_);
  auto outs = net_->Run(rgb, {kTinyMeanRgb, 255.0f});
  if (!outs.ok()) return outs.status();
  return (*outs)[0];
}

std::vector<FaceDetection> TinyFaceDetector::Decode(const cv::Mat& grid, float correction_x,
                                                    float correction_y) const {
  const int cells = grid.size[2];
  const size_t plane = static_cast<size_t>(cells) * cells;
  const float* v = grid.ptr<float>();
  std::vector<FaceDetection> candidates;
  for (int row = 0; row < cells; ++row) {
    for (int col = 0; col < cells; ++col) {
      for (int a = 0; a < kNumAnchors; ++a) {
        auto at = [&](int k) {
          return v[(a * kBoxEncoding + k) * plane + static_cast<size_t>(row) * cells + col];
        };
        const float score = Sigmoid(at(4));
        if (!(score > options_.score_threshold)) continue;
        const float cx = (col + Sigmoid(at(0))) / cells * correction_x;
        const float cy = (row + Sigmoid(at(1))) / cells * correction_y;
        const float w = std::exp(at(2)) * kAnchors[2 * a] / cells * correction_x;
        const float h = std::exp(at(3)) * kAnchors[2 * a + 1] / cells * correction_y;
        candidates.push_back({score, cv::Rect2f(cx - w / 2, cy - h / 2, w, h)});
      }
    }
  }
  // The package's NMS: stable ascending sort, repeatedly take the last (highest) and drop every
  // remaining box overlapping it by IoU > threshold.
  std::vector<size_t> order(candidates.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return candidates[a].score < candidates[b].score; });
  std::vector<FaceDetection> picked;
  while (!order.empty()) {
    const size_t cur = order.back();
    order.pop_back();
    picked.push_back(candidates[cur]);
    std::vector<size_t> keep;
    for (size_t idx : order) {
      if (Iou(candidates[cur].box, candidates[idx].box) <= options_.iou_threshold) {
        keep.push_back(idx);
      }
    }
    order = std::move(keep);
  }
  return picked;
}

absl::StatusOr<std::vector<FaceDetection>> TinyFaceDetector::Detect(const cv::Mat& rgb) {
  auto grid = Forward(rgb);
  if (!grid.ok()) return grid.status();
  return Decode(*grid, 1.0f, 1.0f);
}

absl::StatusOr<std::vector<FaceDetection>> TinyFaceDetector::DetectBgr(const cv::Mat& image) {
  const int size = options_.input_size;
  auto in = PrepareSquareInput(image, size, false);
  if (!in.ok()) return in.status();
  auto grid = Forward(*in);
  if (!grid.ok()) return grid.status();
  // The image fills round(w * scale) x round(h * scale) of the padded square input.
  const float w = static_cast<float>(image.cols), h = static_cast<float>(image.rows);
  const float scale = static_cast<float>(size) / std::max(w, h);
  const float reshaped_w = std::round(w * scale), reshaped_h = std::round(h * scale);
  std::vector<FaceDetection> dets = Decode(*grid, size / reshaped_w, size / reshaped_h);
  for (FaceDetection& d : dets) {
    d.box = cv::Rect2f(d.box.x * w, d.box.y * h, d.box.width * w, d.box.height * h);
  }
  return dets;
}

}  // namespace rubi::faces
