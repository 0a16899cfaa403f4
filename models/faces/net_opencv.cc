// CompiledNet on OpenCV 4.6's dnn module (net_backend.h): one dnn layer per NetDef op, built
// with addLayer/connect.
#include <array>
#include <opencv2/dnn.hpp>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "models/faces/net_backend.h"
#include "models/faces/preprocess.h"

namespace rubi::faces::internal {
namespace {

cv::Mat RowBlob(const std::vector<float>& v) {
  return cv::Mat(1, static_cast<int>(v.size()), CV_32F, const_cast<float*>(v.data())).clone();
}

// Fills `p` with the layer for `op`; returns the dnn layer type.
std::string LayerFor(const Op& op, cv::dnn::LayerParams& p) {
  switch (op.kind) {
    case OpKind::kConv:
    case OpKind::kDepthwise: {
      const bool dw = op.kind == OpKind::kDepthwise;
      const int in_per_group =
          static_cast<int>(op.weights.size()) / (op.c * op.kernel_h * op.kernel_w);
      cv::Mat blob({op.c, in_per_group, op.kernel_h, op.kernel_w}, CV_32F);
      std::copy(op.weights.begin(), op.weights.end(), blob.ptr<float>());
      p.set("kernel_h", op.kernel_h);
      p.set("kernel_w", op.kernel_w);
      p.set("stride", op.stride);
      p.set("pad_h", op.pad_h);
      p.set("pad_w", op.pad_w);
      p.set("num_output", op.c);
      p.set("group", dw ? op.c : 1);
      p.set("bias_term", !op.bias.empty());
      p.blobs.push_back(blob);
      if (!op.bias.empty()) p.blobs.push_back(RowBlob(op.bias));
      return "Convolution";
    }
    case OpKind::kLeakyRelu:
      p.set("negative_slope", op.value);
      return "ReLU";
    case OpKind::kClamp:
      p.set("min_value", op.value);
      p.set("max_value", op.value2);
      return "ReLU6";
    case OpKind::kSum:
      p.set("operation", "sum");
      return "Eltwise";
    case OpKind::kMaxPool:
    case OpKind::kAvgPool:
      p.set("pool", op.kind == OpKind::kMaxPool ? "max" : "ave");
      p.set("kernel_size", op.kernel_h);
      p.set("stride", op.stride);
      p.set("pad", 0);
      p.set("ceil_mode", false);
      return "Pooling";
    case OpKind::kGlobalAvgPool:
      p.set("pool", "ave");
      p.set("global_pooling", true);
      return "Pooling";
    case OpKind::kPad: {
      const int pads[8] = {0, 0, 0, op.pads[0], op.pads[1], op.pads[2], op.pads[3], op.pads[4]};
      p.set("paddings", cv::dnn::DictValue::arrayInt(pads, 8));
      p.set("value", op.value);
      p.set("type", "constant");
      return "Padding";
    }
    case OpKind::kFc: {
      const int in = static_cast<int>(op.weights.size()) / op.c;
      cv::Mat w(op.c, in, CV_32F);
      std::copy(op.weights.begin(), op.weights.end(), w.ptr<float>());
      p.set("num_output", op.c);
      p.set("bias_term", !op.bias.empty());
      p.set("axis", 1);
      p.blobs.push_back(w);
      if (!op.bias.empty()) p.blobs.push_back(RowBlob(op.bias));
      return "InnerProduct";
    }
    case OpKind::kInput:
      break;
  }
  return "";
}

class OpenCvNet : public CompiledNet {
 public:
  OpenCvNet(const NetDef& def, const std::vector<Node>& outputs) : input_(def.ops[0]) {
    for (const Node& n : outputs) {
      names_.push_back(absl::StrCat("op", n.id));
      const Op& op = def.ops[n.id];
      shapes_.push_back({1, op.c, op.h, op.w});
    }
  }

  cv::dnn::Net& net() { return net_; }

  absl::StatusOr<std::vector<cv::Mat>> Run(const cv::Mat& rgb, const InputNorm& norm) override {
    if (absl::Status s = CheckNetInput(input_, rgb); !s.ok()) return s;
    try {
      net_.setInput(ToNchwBlob(rgb, norm.mean, norm.divisor), "data");
      std::vector<cv::Mat> outs;
      net_.forward(outs, names_);
      for (size_t k = 0; k < outs.size(); ++k) {
        // A copy (the net reuses its buffers on the next call), always 4-D (InnerProduct is 2-D).
        if (outs[k].total() != static_cast<size_t>(shapes_[k][1]) * shapes_[k][2] * shapes_[k][3]) {
          return absl::InternalError(
              absl::StrCat("OpenCV dnn output ", k, " has ", outs[k].total(), " values"));
        }
        outs[k] = outs[k].clone().reshape(1, 4, shapes_[k].data());
      }
      return outs;
    } catch (const cv::Exception& e) {
      return absl::InternalError(absl::StrCat("OpenCV dnn forward failed: ", e.what()));
    }
  }

 private:
  Op input_;
  cv::dnn::Net net_;
  std::vector<std::string> names_;
  std::vector<std::array<int, 4>> shapes_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<CompiledNet>> CompileOpenCv(const NetDef& def,
                                                           const std::vector<Node>& outputs) {
  auto net = std::make_unique<OpenCvNet>(def, outputs);
  cv::dnn::Net& dnn = net->net();
  dnn.setInputsNames({"data"});
  std::vector<int> layer_id(def.ops.size(), 0);  // op 0 = the input layer (id 0)
  try {
    for (size_t i = 1; i < def.ops.size(); ++i) {
      const Op& op = def.ops[i];
      cv::dnn::LayerParams p;
      p.type = LayerFor(op, p);
      p.name = absl::StrCat("op", i);
      if (p.type.empty()) return absl::InvalidArgumentError(absl::StrCat("op ", i, " is an input"));
      layer_id[i] = dnn.addLayer(p.name, p.type, p);
      for (size_t k = 0; k < op.inputs.size(); ++k) {
        dnn.connect(layer_id[op.inputs[k]], 0, layer_id[i], static_cast<int>(k));
      }
    }
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("OpenCV dnn refused a layer: ", e.what()));
  }
  dnn.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  dnn.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  return std::unique_ptr<CompiledNet>(std::move(net));
}

}  // namespace rubi::faces::internal
