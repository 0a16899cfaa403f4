// FaceExpressionNet and FaceLandmark68Net: both are the package's "face feature extractor"
// (dense blocks of depthwise-separable convs, 112x112 input) followed by one fully connected
// layer (7 logits + softmax, or 136 landmark coordinates).
#include <algorithm>
#include <cmath>
#include <cstdlib>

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

Node SeparableConv(GraphBuilder& g, const Node& x, const std::string& prefix, int stride) {
  const Node dw = g.Depthwise(x, prefix + "/depthwise_filter", stride, Pad::kSame);
  return g.Conv(dw, prefix + "/pointwise_filter", g.Vec(prefix + "/bias", -1), 1, Pad::kSame);
}

// denseBlock3/denseBlock4: every conv after the first sees the ReLU of the sum of all earlier
// outputs of the block; the block returns the ReLU of the sum of all of them.
Node DenseBlock(GraphBuilder& g, const Node& x, const std::string& prefix, int convs, bool first) {
  Node out0 =
      first ? g.Conv(x, prefix + "/conv0/filters", g.Vec(prefix + "/conv0/bias", -1), 2, Pad::kSame)
            : SeparableConv(g, x, prefix + "/conv0", 2);
  out0 = g.Relu(out0);
  std::vector<Node> outs = {out0};
  Node in = out0;
  for (int i = 1; i < convs; ++i) {
    outs.push_back(SeparableConv(g, in, absl::StrCat(prefix, "/conv", i), 1));
    in = g.Relu(g.Sum(outs));
  }
  return in;
}

// Builds and compiles extractor + fc (logits or coordinates; softmax is left to the caller).
absl::StatusOr<std::unique_ptr<internal::CompiledNet>> BuildFeatureNet(
    const std::filesystem::path& manifest, bool tiny, int fc_out, NetBackend backend) {
  auto weights = TfjsWeights::Load(manifest);
  if (!weights.ok()) return weights.status();
  GraphBuilder g(*weights, 3, 112, 112);
  Node x = g.input();
  const int blocks = tiny ? 3 : 4;
  const int convs = tiny ? 3 : 4;
  for (int b = 0; b < blocks; ++b) x = DenseBlock(g, x, absl::StrCat("dense", b), convs, b == 0);
  x = tiny ? g.AvgPool(x, 14, 2) : g.AvgPool(x, 7, 2);
  x = g.Fc(x, "fc/weights", g.Vec("fc/bias", fc_out));
  if (!g.status().ok()) return g.status();
  if (x.c != fc_out || x.h != 1 || x.w != 1) {
    return absl::InvalidArgumentError(absl::StrCat(manifest.string(), ": network ends in ", x.c,
                                                   "x", x.h, "x", x.w, ", expected ", fc_out));
  }
  return internal::CompileNet(g.Take(), {x}, backend);
}

absl::StatusOr<cv::Mat> RunFeatureNet(internal::CompiledNet& net, std::mutex& mu,
                                      const cv::Mat& rgb, int expected) {
  std::lock_guard<std::mutex> lock(mu);
  auto outs = net.Run(rgb, {kFaceMeanRgb, 255.0f});
  if (!outs.ok()) return outs.status();
  cv::Mat out = (*outs)[0];
  if (static_cast<int>(out.total()) != expected) {
    return absl::InternalError(
        absl::StrCat("network produced ", out.total(), " values, expected ", expected));
  }
  return out;
}

// Softmax in double, shifted by the largest logit (the package's tf.softmax is float; the
// difference is far below the agreement tolerance).
FaceExpressionNet::Probabilities Softmax7(const float* logits) {
  const float top = *std::max_element(logits, logits + 7);
  double sum = 0.0;
  for (int i = 0; i < 7; ++i) sum += std::exp(static_cast<double>(logits[i]) - top);
  FaceExpressionNet::Probabilities p;
  for (int i = 0; i < 7; ++i) {
    p[i] = static_cast<float>(std::exp(static_cast<double>(logits[i]) - top) / sum);
  }
  return p;
}

// Every crop padded and resized to 112 and run as one batch; the first output of each.
absl::StatusOr<std::vector<cv::Mat>> RunFeatureNetBatch(internal::CompiledNet& net, std::mutex& mu,
                                                        const std::vector<cv::Mat>& crops,
                                                        int expected) {
  std::vector<cv::Mat> inputs;
  inputs.reserve(crops.size());
  for (const cv::Mat& crop : crops) {
    auto in = PrepareSquareInput(crop, 112, true);
    if (!in.ok()) return in.status();
    inputs.push_back(std::move(*in));
  }
  std::lock_guard<std::mutex> lock(mu);
  auto outs = net.RunBatch(inputs, {kFaceMeanRgb, 255.0f});
  if (!outs.ok()) return outs.status();
  std::vector<cv::Mat> result;
  result.reserve(outs->size());
  for (std::vector<cv::Mat>& o : *outs) {
    if (static_cast<int>(o[0].total()) != expected) {
      return absl::InternalError(
          absl::StrCat("network produced ", o[0].total(), " values, expected ", expected));
    }
    result.push_back(std::move(o[0]));
  }
  return result;
}

// The package's postProcess: relative points scaled to the padded square, half the padding
// subtracted (pixels of a crop of w x h).
FaceLandmark68Net::Points ToCropPixels(const float* v, int crop_w, int crop_h) {
  const float w = static_cast<float>(crop_w), h = static_cast<float>(crop_h);
  const float side = std::max(w, h);
  const float pad_x = w < h ? (h - w) / 2.0f : 0.0f;
  const float pad_y = h < w ? (w - h) / 2.0f : 0.0f;
  FaceLandmark68Net::Points pts;
  for (int i = 0; i < 68; ++i) {
    pts[i] = cv::Point2f(v[2 * i] * side - pad_x, v[2 * i + 1] * side - pad_y);
  }
  return pts;
}

}  // namespace

absl::StatusOr<std::unique_ptr<FaceExpressionNet>> FaceExpressionNet::Create(
    const std::filesystem::path& model_dir, NetBackend backend) {
  std::unique_ptr<FaceExpressionNet> n(new FaceExpressionNet());
  auto net =
      BuildFeatureNet(model_dir / "face_expression_model-weights_manifest.json", false, 7, backend);
  if (!net.ok()) return net.status();
  n->net_ = std::move(*net);
  return n;
}

absl::StatusOr<FaceExpressionNet::Probabilities> FaceExpressionNet::Run(const cv::Mat& rgb112) {
  auto out = RunFeatureNet(*net_, mu_, rgb112, 7);
  if (!out.ok()) return out.status();
  return Softmax7(out->ptr<float>());
}

absl::StatusOr<std::vector<FaceExpressionNet::Probabilities>> FaceExpressionNet::RunBgrBatch(
    const std::vector<cv::Mat>& face_crops) {
  auto outs = RunFeatureNetBatch(*net_, mu_, face_crops, 7);
  if (!outs.ok()) return outs.status();
  std::vector<Probabilities> result;
  for (const cv::Mat& o : *outs) result.push_back(Softmax7(o.ptr<float>()));
  return result;
}

absl::StatusOr<FaceExpressionNet::Probabilities> FaceExpressionNet::RunBgr(
    const cv::Mat& face_crop) {
  auto in = PrepareSquareInput(face_crop, kInputSize, true);
  if (!in.ok()) return in.status();
  return Run(*in);
}

absl::StatusOr<std::unique_ptr<FaceLandmark68Net>> FaceLandmark68Net::Create(
    const std::filesystem::path& model_dir, bool tiny, NetBackend backend) {
  std::unique_ptr<FaceLandmark68Net> n(new FaceLandmark68Net());
  const char* manifest = tiny ? "face_landmark_68_tiny_model-weights_manifest.json"
                              : "face_landmark_68_model-weights_manifest.json";
  auto net = BuildFeatureNet(model_dir / manifest, tiny, 136, backend);
  if (!net.ok()) return net.status();
  n->net_ = std::move(*net);
  return n;
}

absl::StatusOr<FaceLandmark68Net::Points> FaceLandmark68Net::Run(const cv::Mat& rgb112) {
  auto out = RunFeatureNet(*net_, mu_, rgb112, 136);
  if (!out.ok()) return out.status();
  Points pts;
  const float* v = out->ptr<float>();
  for (int i = 0; i < 68; ++i) pts[i] = cv::Point2f(v[2 * i], v[2 * i + 1]);
  return pts;
}

absl::StatusOr<FaceLandmark68Net::Points> FaceLandmark68Net::RunBgr(const cv::Mat& face_crop) {
  auto in = PrepareSquareInput(face_crop, kInputSize, true);
  if (!in.ok()) return in.status();
  auto out = RunFeatureNet(*net_, mu_, *in, 136);
  if (!out.ok()) return out.status();
  return ToCropPixels(out->ptr<float>(), face_crop.cols, face_crop.rows);
}

absl::StatusOr<std::vector<FaceLandmark68Net::Points>> FaceLandmark68Net::RunBgrBatch(
    const std::vector<cv::Mat>& face_crops) {
  auto outs = RunFeatureNetBatch(*net_, mu_, face_crops, 136);
  if (!outs.ok()) return outs.status();
  std::vector<Points> result;
  for (size_t i = 0; i < outs->size(); ++i) {
    result.push_back(ToCropPixels((*outs)[i].ptr<float>(), face_crops[i].cols, face_crops[i].rows));
  }
  return result;
}

}  // namespace rubi::faces
