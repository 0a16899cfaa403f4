// FaceRecognitionNet: the package's ResNet-34-like descriptor net (dlib's model). Each conv is
// followed by a per-channel affine "scale" layer, which is folded into the conv here:
// (conv(x) + b) * s + t == conv_{w*s}(x) + (b*s + t).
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

Node ConvScaled(GraphBuilder& g, const Node& x, const std::string& prefix, int stride, Pad pad,
                bool relu) {
  std::vector<float> bias = g.Vec(prefix + "/conv/bias", -1);
  const std::vector<float> s = g.Vec(prefix + "/scale/weights", static_cast<int>(bias.size()));
  const std::vector<float> t = g.Vec(prefix + "/scale/biases", static_cast<int>(bias.size()));
  for (size_t i = 0; i < bias.size() && i < s.size() && i < t.size(); ++i) {
    bias[i] = bias[i] * s[i] + t[i];
  }
  Node y = g.Conv(x, prefix + "/conv/filters", bias, stride, pad, s);
  return relu ? g.Relu(y) : y;
}

Node Residual(GraphBuilder& g, const Node& x, const std::string& prefix) {
  Node out = ConvScaled(g, x, prefix + "/conv1", 1, Pad::kSame, true);
  out = ConvScaled(g, out, prefix + "/conv2", 1, Pad::kSame, false);
  return g.Relu(g.Sum({out, x}));
}

// The shortcut is a 2x2 average pool, zero-padded in channels; when the strided 'valid' conv
// comes out one pixel smaller than the pooled map, the package zero-pads the conv output at the
// bottom/right.
Node ResidualDown(GraphBuilder& g, const Node& x, const std::string& prefix) {
  Node out = ConvScaled(g, x, prefix + "/conv1", 2, Pad::kValid, true);
  out = ConvScaled(g, out, prefix + "/conv2", 1, Pad::kSame, false);
  Node pooled = g.AvgPool(x, 2, 2);
  if (pooled.h != out.h || pooled.w != out.w) out = g.PadConst(out, 0, 0, 1, 0, 1, 0.0f);
  if (pooled.c != out.c) pooled = g.PadConst(pooled, out.c - pooled.c, 0, 0, 0, 0, 0.0f);
  return g.Relu(g.Sum({pooled, out}));
}

}  // namespace

absl::StatusOr<std::unique_ptr<FaceRecognitionNet>> FaceRecognitionNet::Create(
    const std::filesystem::path& model_dir, NetBackend backend) {
  const std::filesystem::path manifest = model_dir / "face_recognition_model-weights_manifest.json";
  auto weights = TfjsWeights::Load(manifest);
  if (!weights.ok()) return weights.status();
  std::unique_ptr<FaceRecognitionNet> n(new FaceRecognitionNet());
  GraphBuilder g(*weights, 3, kInputSize, kInputSize);
  Node x = ConvScaled(g, g.input(), "conv32_down", 2, Pad::kValid, true);
  x = g.MaxPool(x, 3, 2, Pad::kValid);
  for (const char* p : {"conv32_1", "conv32_2", "conv32_3"}) x = Residual(g, x, p);
  x = ResidualDown(g, x, "conv64_down");
  for (const char* p : {"conv64_1", "conv64_2", "conv64_3"}) x = Residual(g, x, p);
  x = ResidualDown(g, x, "conv128_down");
  for (const char* p : {"conv128_1", "conv128_2"}) x = Residual(g, x, p);
  x = ResidualDown(g, x, "conv256_down");
  for (const char* p : {"conv256_1", "conv256_2"}) x = Residual(g, x, p);
  x = ResidualDown(g, x, "conv256_down_out");
  x = g.GlobalAvgPool(x);
  x = g.Fc(x, "fc", {});
  if (!g.status().ok()) return g.status();
  if (x.c != 128) {
    return absl::InvalidArgumentError(
        absl::StrCat(manifest.string(), ": descriptor has ", x.c, " values, expected 128"));
  }
  auto net = internal::CompileNet(g.Take(), {x}, backend);
  if (!net.ok()) return net.status();
  n->net_ = std::move(*net);
  return n;
}

absl::StatusOr<FaceRecognitionNet::Descriptor> FaceRecognitionNet::Run(const cv::Mat& rgb150) {
  std::lock_guard<std::mutex> lock(mu_);
  auto outs = net_->Run(rgb150, {kFaceMeanRgb, 255.0f});
  if (!outs.ok()) return outs.status();
  const cv::Mat& out = (*outs)[0];
  if (out.total() != 128) {
    return absl::InternalError(absl::StrCat("descriptor has ", out.total(), " values"));
  }
  Descriptor d;
  for (int i = 0; i < 128; ++i) d[i] = out.ptr<float>()[i];
  return d;
}

absl::StatusOr<std::vector<FaceRecognitionNet::Descriptor>> FaceRecognitionNet::RunBgrBatch(
    const std::vector<cv::Mat>& face_crops) {
  std::vector<cv::Mat> inputs;
  inputs.reserve(face_crops.size());
  for (const cv::Mat& crop : face_crops) {
    auto in = PrepareSquareInput(crop, kInputSize, true);
    if (!in.ok()) return in.status();
    inputs.push_back(std::move(*in));
  }
  std::lock_guard<std::mutex> lock(mu_);
  auto outs = net_->RunBatch(inputs, {kFaceMeanRgb, 255.0f});
  if (!outs.ok()) return outs.status();
  std::vector<Descriptor> result;
  for (const std::vector<cv::Mat>& o : *outs) {
    if (o[0].total() != 128) {
      return absl::InternalError(absl::StrCat("descriptor has ", o[0].total(), " values"));
    }
    Descriptor d;
    for (int i = 0; i < 128; ++i) d[i] = o[0].ptr<float>()[i];
    result.push_back(d);
  }
  return result;
}

absl::StatusOr<FaceRecognitionNet::Descriptor> FaceRecognitionNet::RunBgr(
    const cv::Mat& face_crop) {
  auto in = PrepareSquareInput(face_crop, kInputSize, true);
  if (!in.ok()) return in.status();
  return Run(*in);
}

}  // namespace rubi::faces
