// SsdMobilenetV1: MobileNetV1 backbone (batch norm folded into the depthwise convs, ReLU6),
// the package's extra feature layers, 6 box predictors, box decoding against Output/extra_dim,
// and the package's score-threshold NMS. The predictors' outputs are decoded here in C++ (it is a
// loop over 5118 anchors) rather than as reshape/concat layers.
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

constexpr float kBatchNormEpsilon = 0.0010000000474974513f;  // the package's constant

Node Pointwise(GraphBuilder& g, const Node& x, const std::string& prefix, int stride) {
  return g.Relu6(g.Conv(x, prefix + "/weights", g.Vec(prefix + "/convolution_bn_offset", -1),
                        stride, Pad::kSame));
}

Node DepthwiseBn(GraphBuilder& g, const Node& x, const std::string& prefix, int stride) {
  const std::string bn = prefix + "/BatchNorm/";
  const std::vector<float> gamma = g.Vec(bn + "gamma", x.c);
  const std::vector<float> beta = g.Vec(bn + "beta", x.c);
  const std::vector<float> mean = g.Vec(bn + "moving_mean", x.c);
  const std::vector<float> var = g.Vec(bn + "moving_variance", x.c);
  std::vector<float> scale(x.c), bias(x.c);
  for (int c = 0; c < x.c; ++c) {
    scale[c] = gamma[c] / std::sqrt(var[c] + kBatchNormEpsilon);
    bias[c] = beta[c] - mean[c] * scale[c];
  }
  return g.Relu6(g.Depthwise(x, prefix + "/depthwise_weights", stride, Pad::kSame, scale, bias));
}

float Sigmoid(float v) { return 1.0f / (1.0f + std::exp(-v)); }

// The package's IOU over [ymin, xmin, ymax, xmax] boxes (corners may be in either order).
float BoxIou(const std::array<float, 4>& a, const std::array<float, 4>& b) {
  const float ay0 = std::min(a[0], a[2]), ax0 = std::min(a[1], a[3]);
  const float ay1 = std::max(a[0], a[2]), ax1 = std::max(a[1], a[3]);
  const float by0 = std::min(b[0], b[2]), bx0 = std::min(b[1], b[3]);
  const float by1 = std::max(b[0], b[2]), bx1 = std::max(b[1], b[3]);
  const float area_a = (ay1 - ay0) * (ax1 - ax0), area_b = (by1 - by0) * (bx1 - bx0);
  if (area_a <= 0 || area_b <= 0) return 0.0f;
  const float inter = std::max(std::min(ay1, by1) - std::max(ay0, by0), 0.0f) *
                      std::max(std::min(ax1, bx1) - std::max(ax0, bx0), 0.0f);
  return inter / (area_a + area_b - inter);
}

}  // namespace

absl::StatusOr<std::unique_ptr<SsdMobilenetV1>> SsdMobilenetV1::Create(
    const std::filesystem::path& model_dir, const Options& options) {
  if (!(options.min_confidence > 0.0f && options.min_confidence < 1.0f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ssd min_confidence ", options.min_confidence, " must be in (0, 1)"));
  }
  if (options.max_results < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("ssd max_results ", options.max_results, " must be >= 1"));
  }
  const std::filesystem::path manifest = model_dir / "ssd_mobilenetv1_model-weights_manifest.json";
  auto weights = TfjsWeights::Load(manifest);
  if (!weights.ok()) return weights.status();
  auto anchors = weights->Get("Output/extra_dim", {1, kNumAnchors, 4});
  if (!anchors.ok()) return anchors.status();

  std::unique_ptr<SsdMobilenetV1> n(new SsdMobilenetV1());
  n->options_ = options;
  n->anchors_ = (*anchors)->values;
  GraphBuilder g(*weights, 3, kInputSize, kInputSize);
  Node x = Pointwise(g, g.input(), "MobilenetV1/Conv2d_0_pointwise", 2);
  Node conv11;
  for (int i = 1; i <= 13; ++i) {
    const int stride = (i == 2 || i == 4 || i == 6 || i == 12) ? 2 : 1;
    x = DepthwiseBn(g, x, absl::StrCat("MobilenetV1/Conv2d_", i, "_depthwise"), stride);
    x = Pointwise(g, x, absl::StrCat("MobilenetV1/Conv2d_", i, "_pointwise"), 1);
    if (i == 11) conv11 = x;
  }
  std::vector<Node> extra(8);
  Node prev = x;
  for (int i = 0; i < 8; ++i) {
    extra[i] = Pointwise(g, prev, absl::StrCat("Prediction/Conv2d_", i, "_pointwise"), i % 2 + 1);
    prev = extra[i];
  }
  const Node features[6] = {conv11, x, extra[1], extra[3], extra[5], extra[7]};
  std::vector<Node> outputs;
  int total = 0;
  for (int i = 0; i < 6; ++i) {
    const std::string p = absl::StrCat("Prediction/BoxPredictor_", i);
    const Node box = g.Conv(features[i], p + "/BoxEncodingPredictor/weights",
                            g.Vec(p + "/BoxEncodingPredictor/biases", -1), 1, Pad::kSame);
    const Node cls = g.Conv(features[i], p + "/ClassPredictor/weights",
                            g.Vec(p + "/ClassPredictor/biases", -1), 1, Pad::kSame);
    if (!g.status().ok()) return g.status();
    if (box.c % 4 != 0 || cls.c != box.c / 4 * 3) {
      return absl::InvalidArgumentError(absl::StrCat(manifest.string(), ": ", p, " has ", box.c,
                                                     " box and ", cls.c, " class channels"));
    }
    total += box.h * box.w * (box.c / 4);
    outputs.push_back(box);
    outputs.push_back(cls);
  }
  if (total != kNumAnchors) {
    return absl::InvalidArgumentError(absl::StrCat(manifest.string(), ": predictors give ", total,
                                                   " anchors, Output/extra_dim has ", kNumAnchors));
  }
  auto net = internal::CompileNet(g.Take(), outputs, options.backend);
  if (!net.ok()) return net.status();
  n->net_ = std::move(*net);
  return n;
}

absl::StatusOr<SsdMobilenetV1::RawOutput> SsdMobilenetV1::Forward(const cv::Mat& rgb512) {
  std::vector<cv::Mat> outs;
  {
    std::lock_guard<std::mutex> lock(mu_);
    // x / 127.5 - 1, as (x - 127.5) / 127.5.
    auto r = net_->Run(rgb512, {{127.5f, 127.5f, 127.5f}, 127.5f});
    if (!r.ok()) return r.status();
    outs = std::move(*r);
  }
  RawOutput raw;
  raw.boxes.reserve(kNumAnchors);
  raw.scores.reserve(kNumAnchors);
  for (size_t p = 0; p + 1 < outs.size(); p += 2) {
    const cv::Mat& box = outs[p];
    const cv::Mat& cls = outs[p + 1];
    const int per_cell = box.size[1] / 4, h = box.size[2], w = box.size[3];
    const size_t plane = static_cast<size_t>(h) * w;
    const float* bv = box.ptr<float>();
    const float* cv_ = cls.ptr<float>();
    // Anchors are ordered (row, col, anchor), the NHWC flattening of the package.
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const size_t cell = static_cast<size_t>(y) * w + x;
        for (int a = 0; a < per_cell; ++a) {
          const size_t k = raw.boxes.size();
          const float* an = &anchors_[k * 4];
          const float size0 = an[2] - an[0], size1 = an[3] - an[1];
          const float c0 = an[0] + size0 / 2, c1 = an[1] + size1 / 2;
          const float e0 = bv[(a * 4 + 0) * plane + cell], e1 = bv[(a * 4 + 1) * plane + cell];
          const float e2 = bv[(a * 4 + 2) * plane + cell], e3 = bv[(a * 4 + 3) * plane + cell];
          const float half0 = std::exp(e2 / 5) * size0 / 2, half1 = std::exp(e3 / 5) * size1 / 2;
          const float ctr0 = e0 / 10 * size0 + c0, ctr1 = e1 / 10 * size1 + c1;
          raw.boxes.push_back({ctr0 - half0, ctr1 - half1, ctr0 + half0, ctr1 + half1});
          raw.scores.push_back(Sigmoid(cv_[(a * 3 + 1) * plane + cell]));
        }
      }
    }
  }
  return raw;
}

std::vector<FaceDetection> SsdMobilenetV1::Select(const RawOutput& raw, float scale_x,
                                                  float scale_y) const {
  const float thr = options_.min_confidence;
  std::vector<size_t> cand;
  for (size_t i = 0; i < raw.scores.size(); ++i) {
    if (raw.scores[i] > thr) cand.push_back(i);
  }
  std::stable_sort(cand.begin(), cand.end(),
                   [&](size_t a, size_t b) { return raw.scores[a] > raw.scores[b]; });
  const size_t max_out = std::min<size_t>(options_.max_results, raw.scores.size());
  std::vector<size_t> selected;
  for (size_t c : cand) {
    if (selected.size() >= max_out) break;
    bool suppressed = false;
    for (size_t j = selected.size(); j-- > 0;) {
      const float iou = BoxIou(raw.boxes[c], raw.boxes[selected[j]]);
      if (iou == 0.0f) continue;
      if (iou > options_.iou_threshold) {
        suppressed = true;
        break;
      }
    }
    if (!suppressed) selected.push_back(c);
  }
  std::vector<FaceDetection> dets;
  for (size_t i : selected) {
    const auto& b = raw.boxes[i];
    const float top = std::max(0.0f, b[0]) * scale_y, bottom = std::min(1.0f, b[2]) * scale_y;
    const float left = std::max(0.0f, b[1]) * scale_x, right = std::min(1.0f, b[3]) * scale_x;
    dets.push_back({raw.scores[i], cv::Rect2f(left, top, right - left, bottom - top)});
  }
  return dets;
}

absl::StatusOr<std::vector<FaceDetection>> SsdMobilenetV1::Detect(const cv::Mat& rgb512) {
  auto raw = Forward(rgb512);
  if (!raw.ok()) return raw.status();
  return Select(*raw, 1.0f, 1.0f);
}

absl::StatusOr<std::vector<FaceDetection>> SsdMobilenetV1::DetectBgr(const cv::Mat& image) {
  auto in = PrepareSquareInput(image, kInputSize, false);
  if (!in.ok()) return in.status();
  auto raw = Forward(*in);
  if (!raw.ok()) return raw.status();
  const float w = static_cast<float>(image.cols), h = static_cast<float>(image.rows);
  const float scale = kInputSize / std::max(w, h);
  std::vector<FaceDetection> dets =
      Select(*raw, kInputSize / std::round(w * scale), kInputSize / std::round(h * scale));
  for (FaceDetection& d : dets) {
    d.box = cv::Rect2f(d.box.x * w, d.box.y * h, d.box.width * w, d.box.height * h);
  }
  return dets;
}

}  // namespace rubi::faces
