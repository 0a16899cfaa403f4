// FaceExpressionNet and FaceLandmark68Net: both are the package's "face feature extractor"
// (dense blocks of depthwise-separable convs, 112x112 input) followed by one fully connected
// layer (7 logits + softmax, or 136 landmark coordinates).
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

// Builds extractor + fc into `net`; returns the output layer name.
absl::StatusOr<std::string> BuildFeatureNet(const std::filesystem::path& manifest, bool tiny,
                                            int fc_out, bool softmax, cv::dnn::Net& net) {
  auto weights = TfjsWeights::Load(manifest);
  if (!weights.ok()) return weights.status();
  GraphBuilder g(*weights, net, 3, 112, 112);
  Node x = g.input();
  const int blocks = tiny ? 3 : 4;
  const int convs = tiny ? 3 : 4;
  for (int b = 0; b < blocks; ++b) x = DenseBlock(g, x, absl::StrCat("dense", b), convs, b == 0);
  x = tiny ? g.AvgPool(x, 14, 2) : g.AvgPool(x, 7, 2);
  x = g.Fc(x, "fc/weights", g.Vec("fc/bias", fc_out));
  if (softmax) {
    cv::dnn::LayerParams p;
    p.name = "softmax";
    p.type = "Softmax";
    p.set("axis", 1);
    const int id = net.addLayer(p.name, p.type, p);
    net.connect(x.id, 0, id, 0);
    x.name = p.name;
  }
  if (!g.status().ok()) return g.status();
  if (x.c != fc_out || x.h != 1 || x.w != 1) {
    return absl::InvalidArgumentError(absl::StrCat(manifest.string(), ": network ends in ", x.c,
                                                   "x", x.h, "x", x.w, ", expected ", fc_out));
  }
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  return x.name;
}

absl::Status CheckInput(const cv::Mat& rgb, int size) {
  if (rgb.type() != CV_32FC3 || rgb.rows != size || rgb.cols != size) {
    return absl::InvalidArgumentError(absl::StrCat("input must be ", size, "x", size,
                                                   " CV_32FC3 RGB; got ", rgb.cols, "x", rgb.rows,
                                                   " of OpenCV type ", rgb.type()));
  }
  return absl::OkStatus();
}

absl::StatusOr<cv::Mat> RunFeatureNet(cv::dnn::Net& net, std::mutex& mu, const std::string& output,
                                      const cv::Mat& rgb, int expected) {
  absl::Status s = CheckInput(rgb, 112);
  if (!s.ok()) return s;
  const cv::Mat blob = ToNchwBlob(rgb, kFaceMeanRgb, 255.0f);
  std::lock_guard<std::mutex> lock(mu);
  auto outs = internal::ForwardNet(net, blob, {output});
  if (!outs.ok()) return outs.status();
  cv::Mat out = (*outs)[0];
  if (static_cast<int>(out.total()) != expected) {
    return absl::InternalError(
        absl::StrCat("network produced ", out.total(), " values, expected ", expected));
  }
  return out;
}

}  // namespace

absl::StatusOr<std::unique_ptr<FaceExpressionNet>> FaceExpressionNet::Create(
    const std::filesystem::path& model_dir) {
  std::unique_ptr<FaceExpressionNet> n(new FaceExpressionNet());
  auto out = BuildFeatureNet(model_dir / "face_expression_model-weights_manifest.json", false, 7,
                             true, n->net_);
  if (!out.ok()) return out.status();
  n->output_ = *out;
  return n;
}

absl::StatusOr<FaceExpressionNet::Probabilities> FaceExpressionNet::Run(const cv::Mat& rgb112) {
  auto out = RunFeatureNet(net_, mu_, output_, rgb112, 7);
  if (!out.ok()) return out.status();
  Probabilities p;
  for (int i = 0; i < 7; ++i) p[i] = out->ptr<float>()[i];
  return p;
}

absl::StatusOr<FaceExpressionNet::Probabilities> FaceExpressionNet::RunBgr(
    const cv::Mat& face_crop) {
  auto in = PrepareSquareInput(face_crop, kInputSize, true);
  if (!in.ok()) return in.status();
  return Run(*in);
}

absl::StatusOr<std::unique_ptr<FaceLandmark68Net>> FaceLandmark68Net::Create(
    const std::filesystem::path& model_dir, bool tiny) {
  std::unique_ptr<FaceLandmark68Net> n(new FaceLandmark68Net());
  const char* manifest = tiny ? "face_landmark_68_tiny_model-weights_manifest.json"
                              : "face_landmark_68_model-weights_manifest.json";
  auto out = BuildFeatureNet(model_dir / manifest, tiny, 136, false, n->net_);
  if (!out.ok()) return out.status();
  n->output_ = *out;
  return n;
}

absl::StatusOr<FaceLandmark68Net::Points> FaceLandmark68Net::Run(const cv::Mat& rgb112) {
  auto out = RunFeatureNet(net_, mu_, output_, rgb112, 136);
  if (!out.ok()) return out.status();
  Points pts;
  const float* v = out->ptr<float>();
  for (int i = 0; i < 68; ++i) pts[i] = cv::Point2f(v[2 * i], v[2 * i + 1]);
  return pts;
}

absl::StatusOr<FaceLandmark68Net::Points> FaceLandmark68Net::RunBgr(const cv::Mat& face_crop) {
  auto in = PrepareSquareInput(face_crop, kInputSize, true);
  if (!in.ok()) return in.status();
  auto rel = Run(*in);
  if (!rel.ok()) return rel.status();
  // The package's postProcess: scale to the padded square, subtract half the padding.
  const float w = static_cast<float>(face_crop.cols), h = static_cast<float>(face_crop.rows);
  const float side = std::max(w, h);
  const float pad_x = w < h ? (h - w) / 2.0f : 0.0f;
  const float pad_y = h < w ? (w - h) / 2.0f : 0.0f;
  Points pts;
  for (int i = 0; i < 68; ++i) {
    pts[i] = cv::Point2f((*rel)[i].x * side - pad_x, (*rel)[i].y * side - pad_y);
  }
  return pts;
}

}  // namespace rubi::faces
