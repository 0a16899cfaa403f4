#include "models/faces/dnn_graph.h"

#include <algorithm>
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

// A k x k pooling of `x` without padding.
Op ValidPool(OpKind kind, const Node& x, int k, int stride) {
  Op op;
  op.kind = kind;
  op.inputs = {x.id};
  op.c = x.c;
  op.h = ValidOut(x.h, k, stride);
  op.w = ValidOut(x.w, k, stride);
  op.kernel_h = op.kernel_w = k;
  op.stride = stride;
  return op;
}

}  // namespace

GraphBuilder::GraphBuilder(const TfjsWeights& weights, int channels, int height, int width)
    : weights_(weights) {
  Op in;
  in.kind = OpKind::kInput;
  in.c = channels;
  in.h = height;
  in.w = width;
  def_.ops.push_back(std::move(in));
}

bool GraphBuilder::Fail(absl::Status s) {
  if (status_.ok()) status_ = std::move(s);
  return false;
}

Node GraphBuilder::Add(Op op) {
  Node n{static_cast<int>(def_.ops.size()), op.c, op.h, op.w};
  def_.ops.push_back(std::move(op));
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
  Op op;
  op.kind = depthwise ? OpKind::kDepthwise : OpKind::kConv;
  const int in_per_group = depthwise ? 1 : cin;
  op.weights.resize(static_cast<size_t>(cout) * in_per_group * kh * kw);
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
          op.weights[((static_cast<size_t>(o) * in_per_group + i) * kh + y) * kw + xk] =
              src[si] * s;
        }
      }
    }
  }
  op.bias = bias;

  Node in = x;
  if (pad == Pad::kSame) {
    const SamePad ph = TfSame(x.h, kh, stride), pw = TfSame(x.w, kw, stride);
    op.h = ph.out;
    op.w = pw.out;
    if (ph.before == ph.after && pw.before == pw.after) {
      op.pad_h = ph.before;
      op.pad_w = pw.before;
    } else {
      in = PadConst(x, 0, ph.before, ph.after, pw.before, pw.after, 0.0f);
    }
  } else {
    op.h = ValidOut(x.h, kh, stride);
    op.w = ValidOut(x.w, kw, stride);
  }
  if (op.h < 1 || op.w < 1) {
    Fail(absl::InvalidArgumentError(
        absl::StrCat("'", filters, "' on a ", x.h, "x", x.w, " input leaves no output")));
    return x;
  }
  op.inputs = {in.id};
  op.c = cout;
  op.kernel_h = kh;
  op.kernel_w = kw;
  op.stride = stride;
  return Add(std::move(op));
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
  Op op;
  op.kind = OpKind::kLeakyRelu;
  op.inputs = {x.id};
  op.c = x.c;
  op.h = x.h;
  op.w = x.w;
  op.value = slope;
  return Add(std::move(op));
}

Node GraphBuilder::Relu6(const Node& x) {
  if (!status_.ok()) return x;
  Op op;
  op.kind = OpKind::kClamp;
  op.inputs = {x.id};
  op.c = x.c;
  op.h = x.h;
  op.w = x.w;
  op.value = 0.0f;
  op.value2 = 6.0f;
  return Add(std::move(op));
}

Node GraphBuilder::Sum(const std::vector<Node>& xs) {
  if (!status_.ok()) return xs.front();
  Op op;
  op.kind = OpKind::kSum;
  for (const Node& n : xs) {
    if (n.c != xs[0].c || n.h != xs[0].h || n.w != xs[0].w) {
      Fail(absl::InternalError(absl::StrCat("sum of mismatched shapes at op ", n.id)));
      return xs.front();
    }
    op.inputs.push_back(n.id);
  }
  op.c = xs[0].c;
  op.h = xs[0].h;
  op.w = xs[0].w;
  return Add(std::move(op));
}

Node GraphBuilder::MaxPool(const Node& x, int k, int stride, Pad pad) {
  if (!status_.ok()) return x;
  Node in = x;
  if (pad == Pad::kSame) {
    const SamePad ph = TfSame(x.h, k, stride), pw = TfSame(x.w, k, stride);
    // TF ignores padded cells in a max; -FLT_MAX never wins a max over real values.
    if (ph.before + ph.after + pw.before + pw.after > 0) {
      in = PadConst(x, 0, ph.before, ph.after, pw.before, pw.after, -FLT_MAX);
    }
  }
  return Add(ValidPool(OpKind::kMaxPool, in, k, stride));
}

Node GraphBuilder::AvgPool(const Node& x, int k, int stride) {
  if (!status_.ok()) return x;
  return Add(ValidPool(OpKind::kAvgPool, x, k, stride));
}

Node GraphBuilder::GlobalAvgPool(const Node& x) {
  if (!status_.ok()) return x;
  Op op;
  op.kind = OpKind::kGlobalAvgPool;
  op.inputs = {x.id};
  op.c = x.c;
  op.h = op.w = 1;
  return Add(std::move(op));
}

Node GraphBuilder::PadConst(const Node& x, int c_after, int top, int bottom, int left, int right,
                            float value) {
  if (!status_.ok()) return x;
  Op op;
  op.kind = OpKind::kPad;
  op.inputs = {x.id};
  op.c = x.c + c_after;
  op.h = x.h + top + bottom;
  op.w = x.w + left + right;
  const int pads[5] = {c_after, top, bottom, left, right};
  std::copy(pads, pads + 5, op.pads);
  op.value = value;
  return Add(std::move(op));
}

Node GraphBuilder::Fc(const Node& x, const std::string& weights, const std::vector<float>& bias) {
  if (!status_.ok()) return x;
  if (x.h != 1 || x.w != 1) {
    Fail(absl::InternalError(
        absl::StrCat("fully connected '", weights, "' on a ", x.h, "x", x.w, " map")));
    return x;
  }
  const int in = x.c;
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
  Op op;
  op.kind = OpKind::kFc;
  op.inputs = {x.id};
  op.c = out;
  op.h = op.w = 1;
  op.weights.resize(static_cast<size_t>(out) * in);
  for (int o = 0; o < out; ++o) {
    for (int i = 0; i < in; ++i) {
      op.weights[static_cast<size_t>(o) * in + i] = (*t)->values[static_cast<size_t>(i) * out + o];
    }
  }
  op.bias = bias;
  return Add(std::move(op));
}

}  // namespace rubi::faces::internal
