#include "models/faces/dnn_graph.h"

#include <cfloat>

#include "absl/strings/str_cat.h"

namespace rubi::faces::internal {
namespace {

struct SamePad {
  int out, before, after;
};

// TensorFlow's 'same' rule for one spatial dimension.
SamePad TfSame(int in, int k, int s) {
  const int out = (in + s - 1) / s;
  const int total = std::max((out - 1) * s + k - in, 0);
  return {out, total / 2, total - total / 2};
}

int ValidOut(int in, int k, int s) { return (in - k) / s + 1; }

}  // namespace

GraphBuilder::GraphBuilder(const TfjsWeights& weights, cv::dnn::Net& net, int channels, int height,
                           int width)
    : weights_(weights), net_(net) {
  input_ = Node{0, "data", channels, height, width};
  net_.setInputsNames({"data"});
}

bool GraphBuilder::Fail(absl::Status s) {
  if (status_.ok()) status_ = std::move(s);
  return false;
}

Node GraphBuilder::Add(const std::string& type, cv::dnn::LayerParams& params,
                       const std::vector<Node>& inputs, int c, int h, int w) {
  Node n;
  n.name = absl::StrCat(type, "_", counter_++);
  n.c = c;
  n.h = h;
  n.w = w;
  params.name = n.name;
  params.type = type;
  n.id = net_.addLayer(n.name, type, params);
  for (size_t i = 0; i < inputs.size(); ++i) {
    net_.connect(inputs[i].id, 0, n.id, static_cast<int>(i));
  }
  return n;
}

std::vector<float> GraphBuilder::Vec(const std::string& name, int n) {
  if (!status_.ok()) return std::vector<float>(std::max(n, 0), 0.0f);
  auto t = weights_.Get(name, {n});
  if (!t.ok()) {
    Fail(t.status());
    return std::vector<float>(std::max(n, 0), 0.0f);
  }
  return (*t)->values;
}

Node GraphBuilder::ConvImpl(const Node& x, const std::string& filters, bool depthwise,
                            const std::vector<float>& bias, int stride, Pad pad,
                            const std::vector<float>& out_scale) {
  if (!status_.ok()) return x;
  auto t = weights_.Get(filters, {-1, -1, x.c, depthwise ? 1 : -1});
  if (!t.ok()) {
    Fail(t.status());
    return x;
  }
  const auto& shape = (*t)->shape;
  const int kh = shape[0], kw = shape[1], cin = shape[2];
  const int cout = depthwise ? cin : shape[3];
  if (!bias.empty() && static_cast<int>(bias.size()) != cout) {
    Fail(absl::InvalidArgumentError(absl::StrCat(weights_.manifest_path(), ": bias for '", filters,
                                                 "' has ", bias.size(), " values, filters have ",
                                                 cout, " outputs")));
    return x;
  }
  if (!out_scale.empty() && static_cast<int>(out_scale.size()) != cout) {
    Fail(absl::InvalidArgumentError(absl::StrCat(weights_.manifest_path(), ": scale for '", filters,
                                                 "' has ", out_scale.size(), " values, expected ",
                                                 cout)));
    return x;
  }
  const int in_per_group = depthwise ? 1 : cin;
  cv::Mat blob({cout, in_per_group, kh, kw}, CV_32F);
  float* dst = blob.ptr<float>();
  const std::vector<float>& src = (*t)->values;
  const int tf_out = depthwise ? 1 : cout;
  for (int o = 0; o < cout; ++o) {
    const float s = out_scale.empty() ? 1.0f : out_scale[o];
    for (int i = 0; i < in_per_group; ++i) {
      for (int y = 0; y < kh; ++y) {
        for (int xk = 0; xk < kw; ++xk) {
          // TF index [y][xk][in][out]; for depthwise "in" is the channel o and "out" is 0.
          const int tin = depthwise ? o : i;
          const int tout = depthwise ? 0 : o;
          const size_t si = ((static_cast<size_t>(y) * kw + xk) * cin + tin) * tf_out + tout;
          dst[((static_cast<size_t>(o) * in_per_group + i) * kh + y) * kw + xk] = src[si] * s;
        }
      }
    }
  }

  Node in = x;
  int pad_h = 0, pad_w = 0, out_h, out_w;
  if (pad == Pad::kSame) {
    const SamePad ph = TfSame(x.h, kh, stride), pw = TfSame(x.w, kw, stride);
    out_h = ph.out;
    out_w = pw.out;
    if (ph.before == ph.after && pw.before == pw.after) {
      pad_h = ph.before;
      pad_w = pw.before;
    } else {
      in = PadConst(x, 0, ph.before, ph.after, pw.before, pw.after, 0.0f);
    }
  } else {
    out_h = ValidOut(x.h, kh, stride);
    out_w = ValidOut(x.w, kw, stride);
  }

  cv::dnn::LayerParams p;
  p.set("kernel_h", kh);
  p.set("kernel_w", kw);
  p.set("stride", stride);
  p.set("pad_h", pad_h);
  p.set("pad_w", pad_w);
  p.set("num_output", cout);
  p.set("group", depthwise ? cout : 1);
  p.set("bias_term", !bias.empty());
  p.blobs.push_back(blob);
  if (!bias.empty())
    p.blobs.push_back(cv::Mat(1, cout, CV_32F, const_cast<float*>(bias.data())).clone());
  return Add("Convolution", p, {in}, cout, out_h, out_w);
}

Node GraphBuilder::Conv(const Node& x, const std::string& filters, const std::vector<float>& bias,
                        int stride, Pad pad, const std::vector<float>& out_scale) {
  return ConvImpl(x, filters, false, bias, stride, pad, out_scale);
}

Node GraphBuilder::Depthwise(const Node& x, const std::string& filters, int stride, Pad pad,
                             const std::vector<float>& out_scale, const std::vector<float>& bias) {
  return ConvImpl(x, filters, true, bias, stride, pad, out_scale);
}

Node GraphBuilder::Relu(const Node& x) { return Leaky(x, 0.0f); }

Node GraphBuilder::Leaky(const Node& x, float slope) {
  if (!status_.ok()) return x;
  cv::dnn::LayerParams p;
  p.set("negative_slope", slope);
  return Add("ReLU", p, {x}, x.c, x.h, x.w);
}

Node GraphBuilder::Relu6(const Node& x) {
  if (!status_.ok()) return x;
  cv::dnn::LayerParams p;
  p.set("min_value", 0.0f);
  p.set("max_value", 6.0f);
  return Add("ReLU6", p, {x}, x.c, x.h, x.w);
}

Node GraphBuilder::Sum(const std::vector<Node>& xs) {
  if (!status_.ok()) return xs.front();
  for (const Node& n : xs) {
    if (n.c != xs[0].c || n.h != xs[0].h || n.w != xs[0].w) {
      Fail(absl::InternalError(absl::StrCat("sum of mismatched shapes at ", n.name)));
      return xs.front();
    }
  }
  cv::dnn::LayerParams p;
  p.set("operation", "sum");
  return Add("Eltwise", p, xs, xs[0].c, xs[0].h, xs[0].w);
}

Node GraphBuilder::MaxPool(const Node& x, int k, int stride, Pad pad) {
  if (!status_.ok()) return x;
  Node in = x;
  int out_h = ValidOut(x.h, k, stride), out_w = ValidOut(x.w, k, stride);
  if (pad == Pad::kSame) {
    const SamePad ph = TfSame(x.h, k, stride), pw = TfSame(x.w, k, stride);
    out_h = ph.out;
    out_w = pw.out;
    // TF ignores padded cells in a max; -FLT_MAX never wins a max over real values.
    if (ph.before + ph.after + pw.before + pw.after > 0) {
      in = PadConst(x, 0, ph.before, ph.after, pw.before, pw.after, -FLT_MAX);
    }
  }
  cv::dnn::LayerParams p;
  p.set("pool", "max");
  p.set("kernel_size", k);
  p.set("stride", stride);
  p.set("pad", 0);
  p.set("ceil_mode", false);
  return Add("Pooling", p, {in}, x.c, out_h, out_w);
}

Node GraphBuilder::AvgPool(const Node& x, int k, int stride) {
  if (!status_.ok()) return x;
  cv::dnn::LayerParams p;
  p.set("pool", "ave");
  p.set("kernel_size", k);
  p.set("stride", stride);
  p.set("pad", 0);
  p.set("ceil_mode", false);
  return Add("Pooling", p, {x}, x.c, ValidOut(x.h, k, stride), ValidOut(x.w, k, stride));
}

Node GraphBuilder::GlobalAvgPool(const Node& x) {
  if (!status_.ok()) return x;
  cv::dnn::LayerParams p;
  p.set("pool", "ave");
  p.set("global_pooling", true);
  return Add("Pooling", p, {x}, x.c, 1, 1);
}

Node GraphBuilder::PadConst(const Node& x, int c_after, int top, int bottom, int left, int right,
                            float value) {
  if (!status_.ok()) return x;
  cv::dnn::LayerParams p;
  const int pads[8] = {0, 0, 0, c_after, top, bottom, left, right};
  p.set("paddings", cv::dnn::DictValue::arrayInt(pads, 8));
  p.set("value", value);
  p.set("type", "constant");
  return Add("Padding", p, {x}, x.c + c_after, x.h + top + bottom, x.w + left + right);
}

Node GraphBuilder::Fc(const Node& x, const std::string& weights, const std::vector<float>& bias) {
  if (!status_.ok()) return x;
  const int in = x.c * x.h * x.w;
  auto t = weights_.Get(weights, {in, -1});
  if (!t.ok()) {
    Fail(t.status());
    return x;
  }
  const int out = (*t)->shape[1];
  if (!bias.empty() && static_cast<int>(bias.size()) != out) {
    Fail(
        absl::InvalidArgumentError(absl::StrCat(weights_.manifest_path(), ": bias for '", weights,
                                                "' has ", bias.size(), " values, expected ", out)));
    return x;
  }
  cv::Mat w(out, in, CV_32F);
  for (int o = 0; o < out; ++o) {
    for (int i = 0; i < in; ++i) w.at<float>(o, i) = (*t)->values[static_cast<size_t>(i) * out + o];
  }
  cv::dnn::LayerParams p;
  p.set("num_output", out);
  p.set("bias_term", !bias.empty());
  p.set("axis", 1);
  p.blobs.push_back(w);
  if (!bias.empty())
    p.blobs.push_back(cv::Mat(1, out, CV_32F, const_cast<float*>(bias.data())).clone());
  return Add("InnerProduct", p, {x}, out, 1, 1);
}

absl::StatusOr<std::vector<cv::Mat>> ForwardNet(cv::dnn::Net& net, const cv::Mat& blob,
                                                const std::vector<std::string>& outputs) {
  try {
    net.setInput(blob, "data");
    std::vector<cv::Mat> outs;
    net.forward(outs, outputs);
    for (cv::Mat& m : outs) m = m.clone();  // the net reuses its buffers on the next call
    return outs;
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("OpenCV dnn forward failed: ", e.what()));
  }
}

}  // namespace rubi::faces::internal
