// Both inference backends (models/faces/net_backend.h) against a naive NCHW evaluator of the
// NetDef ops, on random weights and inputs: catches layout (NHWC vs NCHW, OHWI filters),
// padding, activation-folding and multi-output mistakes without needing the face-api weights.
#include <gtest/gtest.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <vector>

#include "models/faces/dnn_graph.h"
#include "models/faces/net_backend.h"

namespace rubi::faces::internal {
namespace {

using Tensor = std::vector<float>;  // [c][h][w]

float At(const Tensor& t, const Op& s, int c, int y, int x) {
  return t[(static_cast<size_t>(c) * s.h + y) * s.w + x];
}

// The textbook definition of every op kind, in NCHW.
std::vector<Tensor> Evaluate(const NetDef& def, const Tensor& input) {
  std::vector<Tensor> v(def.ops.size());
  v[0] = input;
  for (size_t i = 1; i < def.ops.size(); ++i) {
    const Op& op = def.ops[i];
    const Op& is = def.ops[op.inputs[0]];
    const Tensor& in = v[op.inputs[0]];
    Tensor out(static_cast<size_t>(op.c) * op.h * op.w, 0.0f);
    auto set = [&](int c, int y, int x, float value) {
      out[(static_cast<size_t>(c) * op.h + y) * op.w + x] = value;
    };
    for (int c = 0; c < op.c; ++c) {
      for (int y = 0; y < op.h; ++y) {
        for (int x = 0; x < op.w; ++x) {
          float r = 0.0f;
          switch (op.kind) {
            case OpKind::kConv:
            case OpKind::kDepthwise: {
              const bool dw = op.kind == OpKind::kDepthwise;
              const int groups_in = dw ? 1 : is.c;
              for (int ci = 0; ci < groups_in; ++ci) {
                for (int ky = 0; ky < op.kernel_h; ++ky) {
                  for (int kx = 0; kx < op.kernel_w; ++kx) {
                    const int sy = y * op.stride + ky - op.pad_h,
                              sx = x * op.stride + kx - op.pad_w;
                    if (sy < 0 || sx < 0 || sy >= is.h || sx >= is.w) continue;
                    const float wv =
                        op.weights[((static_cast<size_t>(c) * groups_in + ci) * op.kernel_h + ky) *
                                       op.kernel_w +
                                   kx];
                    r += wv * At(in, is, dw ? c : ci, sy, sx);
                  }
                }
              }
              if (!op.bias.empty()) r += op.bias[c];
              break;
            }
            case OpKind::kLeakyRelu: {
              const float a = At(in, is, c, y, x);
              r = a >= 0 ? a : a * op.value;
              break;
            }
            case OpKind::kClamp:
              r = std::clamp(At(in, is, c, y, x), op.value, op.value2);
              break;
            case OpKind::kSum:
              for (int k : op.inputs) r += At(v[k], def.ops[k], c, y, x);
              break;
            case OpKind::kMaxPool:
            case OpKind::kAvgPool: {
              const bool max = op.kind == OpKind::kMaxPool;
              r = max ? -FLT_MAX : 0.0f;
              for (int ky = 0; ky < op.kernel_h; ++ky) {
                for (int kx = 0; kx < op.kernel_w; ++kx) {
                  const float a = At(in, is, c, y * op.stride + ky, x * op.stride + kx);
                  r = max ? std::max(r, a) : r + a;
                }
              }
              if (!max) r /= static_cast<float>(op.kernel_h * op.kernel_w);
              break;
            }
            case OpKind::kGlobalAvgPool:
              for (int sy = 0; sy < is.h; ++sy)
                for (int sx = 0; sx < is.w; ++sx) r += At(in, is, c, sy, sx);
              r /= static_cast<float>(is.h * is.w);
              break;
            case OpKind::kPad: {
              const int sy = y - op.pads[1], sx = x - op.pads[3];
              const bool inside = c < is.c && sy >= 0 && sx >= 0 && sy < is.h && sx < is.w;
              r = inside ? At(in, is, c, sy, sx) : op.value;
              break;
            }
            case OpKind::kFc:
              for (int k = 0; k < is.c; ++k) {
                r += op.weights[static_cast<size_t>(c) * is.c + k] * in[k];
              }
              if (!op.bias.empty()) r += op.bias[c];
              break;
            case OpKind::kInput:
              break;
          }
          set(c, y, x, r);
        }
      }
    }
    v[i] = std::move(out);
  }
  return v;
}

class Net {
 public:
  explicit Net(int c, int h, int w) {
    Op in;
    in.c = c;
    in.h = h;
    in.w = w;
    def.ops.push_back(in);
  }
  Node Add(Op op, std::vector<int> inputs) {
    op.inputs = std::move(inputs);
    def.ops.push_back(op);
    const int id = static_cast<int>(def.ops.size()) - 1;
    return Node{id, op.c, op.h, op.w};
  }
  Node Conv(const Node& x, int cout, int k, int stride, int pad, bool depthwise, bool bias) {
    Op op;
    op.kind = depthwise ? OpKind::kDepthwise : OpKind::kConv;
    op.c = depthwise ? x.c : cout;
    op.kernel_h = op.kernel_w = k;
    op.stride = stride;
    op.pad_h = op.pad_w = pad;
    op.h = (x.h + 2 * pad - k) / stride + 1;
    op.w = (x.w + 2 * pad - k) / stride + 1;
    op.weights = Random(static_cast<size_t>(op.c) * (depthwise ? 1 : x.c) * k * k);
    if (bias) op.bias = Random(op.c);
    return Add(op, {x.id});
  }
  Node Unary(OpKind kind, const Node& x, float a, float b = 0.0f) {
    Op op;
    op.kind = kind;
    op.c = x.c;
    op.h = x.h;
    op.w = x.w;
    op.value = a;
    op.value2 = b;
    return Add(op, {x.id});
  }
  Node Pool(OpKind kind, const Node& x, int k, int stride) {
    Op op;
    op.kind = kind;
    op.c = x.c;
    op.kernel_h = op.kernel_w = k;
    op.stride = stride;
    op.h = kind == OpKind::kGlobalAvgPool ? 1 : (x.h - k) / stride + 1;
    op.w = kind == OpKind::kGlobalAvgPool ? 1 : (x.w - k) / stride + 1;
    return Add(op, {x.id});
  }
  Node Pad(const Node& x, int c_after, int top, int bottom, int left, int right, float value) {
    Op op;
    op.kind = OpKind::kPad;
    op.c = x.c + c_after;
    op.h = x.h + top + bottom;
    op.w = x.w + left + right;
    const int pads[5] = {c_after, top, bottom, left, right};
    std::copy(pads, pads + 5, op.pads);
    op.value = value;
    return Add(op, {x.id});
  }
  Node Sum(const std::vector<Node>& xs) {
    Op op;
    op.kind = OpKind::kSum;
    op.c = xs[0].c;
    op.h = xs[0].h;
    op.w = xs[0].w;
    std::vector<int> ids;
    for (const Node& n : xs) ids.push_back(n.id);
    return Add(op, ids);
  }
  Node Fc(const Node& x, int out) {
    Op op;
    op.kind = OpKind::kFc;
    op.c = out;
    op.h = op.w = 1;
    op.weights = Random(static_cast<size_t>(out) * x.c);
    op.bias = Random(out);
    return Add(op, {x.id});
  }
  std::vector<float> Random(size_t n) {
    std::vector<float> v(n);
    for (float& f : v) f = static_cast<float>(rng.uniform(-1.0, 1.0));
    return v;
  }

  NetDef def;
  cv::RNG rng{42};
};

// A net using every op kind, the foldable (conv -> ReLU, sum -> ReLU6) and non-foldable (leaky,
// an activation of a value with two readers) patterns, and two outputs of different shapes.
struct Fixture {
  Net net{3, 9, 8};
  std::vector<Node> outputs;
  Fixture() {
    Node x = net.Conv(Node{0, 3, 9, 8}, 6, 3, 1, 1, false, true);
    x = net.Unary(OpKind::kLeakyRelu, x, 0.0f);     // folds into the conv
    Node d = net.Pad(x, 0, 0, 1, 0, 0, 0.0f);       // 'same' for stride 2: 10x8
    d = net.Conv(d, 0, 3, 2, 0, true, false);       // depthwise, stride 2: 4x3
    d = net.Unary(OpKind::kLeakyRelu, d, 0.1f);     // leaky: its own op
    Node p = net.Conv(d, 6, 1, 1, 0, false, true);  // pointwise
    Node s = net.Sum({p, d, d});                    // three inputs
    s = net.Unary(OpKind::kClamp, s, 0.0f, 0.5f);   // folds into the last add
    Node m = net.Pad(s, 2, 0, 0, 0, 1, -FLT_MAX);   // channel + width padding
    m = net.Pool(OpKind::kMaxPool, m, 2, 2);        // 2x2
    Node a = net.Pool(OpKind::kAvgPool, s, 2, 1);   // 3x2
    Node g = net.Pool(OpKind::kGlobalAvgPool, a, 0, 1);
    Node f = net.Fc(g, 5);
    outputs = {f, m};
  }
};

TEST(FacesBackend, BothBackendsMatchTheNaiveDefinition) {
  Fixture fx;
  cv::Mat rgb(9, 8, CV_32FC3);
  fx.net.rng.fill(rgb, cv::RNG::UNIFORM, 0.0, 255.0);
  const InputNorm norm{{120.0f, 110.0f, 100.0f}, 64.0f};
  Tensor input(3 * 9 * 8);
  for (int y = 0; y < 9; ++y)
    for (int x = 0; x < 8; ++x)
      for (int c = 0; c < 3; ++c)
        input[(c * 9 + y) * 8 + x] = (rgb.at<cv::Vec3f>(y, x)[c] - norm.mean[c]) / norm.divisor;
  const std::vector<Tensor> want = Evaluate(fx.net.def, input);
  for (NetBackend b : {NetBackend::kXnnpack, NetBackend::kOpenCv}) {
    auto net = CompileNet(fx.net.def, fx.outputs, b);
    ASSERT_TRUE(net.ok()) << NetBackendName(b) << ": " << net.status();
    for (int run = 0; run < 2; ++run) {  // buffers are reused across runs
      auto outs = (*net)->Run(rgb, norm);
      ASSERT_TRUE(outs.ok()) << outs.status();
      ASSERT_EQ(outs->size(), 2u);
      for (size_t k = 0; k < 2; ++k) {
        const Op& op = fx.net.def.ops[fx.outputs[k].id];
        const cv::Mat& got = (*outs)[k];
        ASSERT_EQ(got.dims, 4);
        ASSERT_EQ(got.size[1], op.c);
        ASSERT_EQ(got.size[2], op.h);
        ASSERT_EQ(got.size[3], op.w);
        const Tensor& w = want[fx.outputs[k].id];
        double max_diff = 0.0;
        for (size_t i = 0; i < w.size(); ++i) {
          max_diff = std::max(max_diff, std::abs(static_cast<double>(got.ptr<float>()[i]) - w[i]));
        }
        EXPECT_LT(max_diff, 1e-4) << NetBackendName(b) << " output " << k;
      }
    }
  }
}

TEST(FacesBackend, RejectsBadInputsAndOutputs) {
  Fixture fx;
  EXPECT_EQ(CompileNet(fx.net.def, {Node{99, 1, 1, 1}}, NetBackend::kXnnpack).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CompileNet(NetDef{}, fx.outputs, NetBackend::kOpenCv).status().code(),
            absl::StatusCode::kInvalidArgument);
  for (NetBackend b : {NetBackend::kXnnpack, NetBackend::kOpenCv}) {
    auto net = CompileNet(fx.net.def, fx.outputs, b);
    ASSERT_TRUE(net.ok()) << net.status();
    const InputNorm norm{{0, 0, 0}, 1.0f};
    EXPECT_EQ((*net)->Run(cv::Mat(8, 9, CV_32FC3), norm).status().code(),
              absl::StatusCode::kInvalidArgument);
    EXPECT_EQ((*net)->Run(cv::Mat(9, 8, CV_8UC3), norm).status().code(),
              absl::StatusCode::kInvalidArgument);
  }
  EXPECT_EQ(ParseNetBackend("xnnpack").value(), NetBackend::kXnnpack);
  EXPECT_EQ(ParseNetBackend("opencv").value(), NetBackend::kOpenCv);
  EXPECT_EQ(ParseNetBackend("cuda").status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rubi::faces::internal
