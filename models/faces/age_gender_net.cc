// AgeGenderNet (age_gender_net.h): TinyXception(2 main blocks) + age / gender heads, built on the
// GraphBuilder (dnn_graph.h) from the package's weight manifest.
#include "models/faces/age_gender_net.h"

#include <algorithm>
#include <cmath>
#include <string>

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

constexpr int kMainBlocks = 2;

// tf.separableConv2d(x, depthwise, pointwise, stride 1, 'same') + bias.
Node Separable(GraphBuilder& g, const Node& x, const std::string& prefix) {
  const Node dw = g.Depthwise(x, prefix + "/depthwise_filter", 1, Pad::kSame);
  return g.Conv(dw, prefix + "/pointwise_filter", g.Vec(prefix + "/bias", -1), 1, Pad::kSame);
}

// Two separable convs (ReLU between; ReLU on the input unless it is the entry block's first),
// a 3x3/2 'same' max pool, plus the strided 1x1 expansion conv of the block's input.
Node ReductionBlock(GraphBuilder& g, const Node& x, const std::string& prefix,
                    bool activate_input) {
  Node out = activate_input ? g.Relu(x) : x;
  out = Separable(g, out, prefix + "/separable_conv0");
  out = Separable(g, g.Relu(out), prefix + "/separable_conv1");
  out = g.MaxPool(out, 3, 2, Pad::kSame);
  const Node shortcut = g.Conv(x, prefix + "/expansion_conv/filters",
                               g.Vec(prefix + "/expansion_conv/bias", -1), 2, Pad::kSame);
  return g.Sum({out, shortcut});
}

Node MainBlock(GraphBuilder& g, const Node& x, const std::string& prefix) {
  Node out = Separable(g, g.Relu(x), prefix + "/separable_conv0");
  out = Separable(g, g.Relu(out), prefix + "/separable_conv1");
  out = Separable(g, g.Relu(out), prefix + "/separable_conv2");
  return g.Sum({out, x});
}

}  // namespace

absl::StatusOr<std::unique_ptr<AgeGenderNet>> AgeGenderNet::Create(
    const std::filesystem::path& model_dir, NetBackend backend) {
  const std::filesystem::path manifest = model_dir / "age_gender_model-weights_manifest.json";
  auto weights = TfjsWeights::Load(manifest);
  if (!weights.ok()) return weights.status();
  GraphBuilder g(*weights, 3, kInputSize, kInputSize);
  Node x = g.Relu(g.Conv(g.input(), "entry_flow/conv_in/filters",
                         g.Vec("entry_flow/conv_in/bias", -1), 2, Pad::kSame));
  x = ReductionBlock(g, x, "entry_flow/reduction_block_0", false);
  x = ReductionBlock(g, x, "entry_flow/reduction_block_1", true);
  for (int i = 0; i < kMainBlocks; ++i)
    x = MainBlock(g, x, absl::StrCat("middle_flow/main_block_", i));
  x = ReductionBlock(g, x, "exit_flow/reduction_block", true);
  x = g.Relu(Separable(g, x, "exit_flow/separable_conv"));
  x = g.AvgPool(x, 7, 2);
  const Node age = g.Fc(x, "fc/age/weights", g.Vec("fc/age/bias", 1));
  const Node gender = g.Fc(x, "fc/gender/weights", g.Vec("fc/gender/bias", 2));
  if (!g.status().ok()) return g.status();
  if (age.c != 1 || gender.c != 2) {
    return absl::InvalidArgumentError(absl::StrCat(manifest.string(), ": heads give ", age.c,
                                                   " age and ", gender.c,
                                                   " gender values, expected 1 and 2"));
  }
  auto net = internal::CompileNet(g.Take(), {age, gender}, backend);
  if (!net.ok()) return net.status();
  std::unique_ptr<AgeGenderNet> n(new AgeGenderNet());
  n->net_ = std::move(*net);
  return n;
}

absl::StatusOr<AgeGender> AgeGenderNet::Run(const cv::Mat& rgb112) {
  std::lock_guard<std::mutex> lock(mu_);
  auto outs = net_->Run(rgb112, {kFaceMeanRgb, 255.0f});
  if (!outs.ok()) return outs.status();
  if (outs->size() != 2 || (*outs)[0].total() != 1 || (*outs)[1].total() != 2) {
    return absl::InternalError("age/gender net produced outputs of unexpected sizes");
  }
  const float* logits = (*outs)[1].ptr<float>();
  // Two-way softmax, shifted by the larger logit.
  const double top = std::max(logits[0], logits[1]);
  const double e0 = std::exp(logits[0] - top), e1 = std::exp(logits[1] - top);
  AgeGender r;
  r.age_years = (*outs)[0].ptr<float>()[0];
  r.male_probability = static_cast<float>(e0 / (e0 + e1));
  return r;
}

absl::StatusOr<AgeGender> AgeGenderNet::RunBgr(const cv::Mat& face_crop) {
  auto in = PrepareSquareInput(face_crop, kInputSize, true);
  if (!in.ok()) return in.status();
  return Run(*in);
}

}  // namespace rubi::faces
