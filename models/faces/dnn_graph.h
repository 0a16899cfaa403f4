// Internal to rubi_faces: a small, backend-neutral network description (NetDef) built layer by
// layer from TensorFlow.js weights, and the builder the face-api nets are written against.
// net_backend.h compiles a NetDef for OpenCV's dnn module or for XNNPACK.
//
// Why our own description rather than an in-memory ONNX file: OpenCV 4.6 has no ONNX writer and
// XNNPACK has no importer, so either route would need a hand-written serialiser plus a round trip
// through another library's op translation; a NetDef is a dozen op kinds, dequantised weights go
// straight in, and every TF convention (filter layout, 'same' padding) is decided in one place -
// here - for both backends.
//
// Conventions of a NetDef:
// - Activations are [1, c, h, w] logically; each backend picks its memory layout.
// - Conv filters are stored [out, in / group, kh, kw] with any per-output scale folded in;
//   depthwise filters [c, 1, kh, kw]; fully connected weights [out, in].
// - TF 'same' padding is computed from the tracked spatial size. When it is asymmetric (stride 2
//   on even sizes pads one pixel at the bottom/right only) an explicit kPad op goes in front and
//   the conv/pool itself gets pad 0, because OpenCV 4.6 rejects asymmetric conv padding and a
//   symmetric pad=1 is silently wrong. Pooling never pads implicitly (no ceil mode).
// Errors are sticky: the first failure (missing tensor, wrong shape) is kept in status() and later
// calls are no-ops, so network code reads as a plain list of layers.
#ifndef RUBI_MODELS_FACES_DNN_GRAPH_H_
#define RUBI_MODELS_FACES_DNN_GRAPH_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "models/faces/tfjs_weights.h"

namespace rubi::faces::internal {

enum class OpKind {
  kInput,      // op 0 of every NetDef, nothing else
  kConv,       // kernel_h x kernel_w, stride, symmetric pad_h / pad_w, weights, optional bias
  kDepthwise,  // same fields, one filter per channel
  kLeakyRelu,  // value = negative slope (0: ReLU)
  kClamp,      // [value, value2] (ReLU6: [0, 6])
  kSum,        // elementwise sum of >= 2 inputs of one shape
  kMaxPool,    // kernel x kernel, stride, no padding
  kAvgPool,    // kernel x kernel, stride, no padding
  kGlobalAvgPool,
  kPad,  // constant `value`; pads = {channels after, top, bottom, left, right}
  kFc,   // input [1, in, 1, 1] -> [1, out, 1, 1]
};

struct Op {
  OpKind kind = OpKind::kInput;
  std::vector<int> inputs;  // indices of earlier ops
  int c = 0, h = 0, w = 0;  // output shape
  int kernel_h = 0, kernel_w = 0, stride = 1, pad_h = 0, pad_w = 0;
  int pads[5] = {0, 0, 0, 0, 0};
  float value = 0.0f, value2 = 0.0f;
  std::vector<float> weights, bias;
};

struct NetDef {
  std::vector<Op> ops;  // topologically ordered; ops[0] is the input
};

// A value in the graph under construction: an op index and its output shape.
struct Node {
  int id = 0;  // 0 = the network input
  int c = 0, h = 0, w = 0;
};

enum class Pad { kSame, kValid };

class GraphBuilder {
 public:
  GraphBuilder(const TfjsWeights& weights, int channels, int height, int width);

  Node input() const { return Node{0, def_.ops[0].c, def_.ops[0].h, def_.ops[0].w}; }
  const absl::Status& status() const { return status_; }
  // The finished description (call once, after the last layer).
  NetDef Take() { return std::move(def_); }

  // 1-D tensor `name` of `n` values (n < 0: any length).
  std::vector<float> Vec(const std::string& name, int n);

  // Regular conv with filters tensor `filters` [k, k, x.c, out]; output channel o is
  // (conv * out_scale[o]) + bias[o]. Empty out_scale means 1, empty bias means none.
  Node Conv(const Node& x, const std::string& filters, const std::vector<float>& bias, int stride,
            Pad pad, const std::vector<float>& out_scale = {});
  // Depthwise conv, filters [k, k, x.c, 1]; same scale/bias convention.
  Node Depthwise(const Node& x, const std::string& filters, int stride, Pad pad,
                 const std::vector<float>& out_scale = {}, const std::vector<float>& bias = {});

  Node Relu(const Node& x);
  Node Leaky(const Node& x, float slope);
  Node Relu6(const Node& x);
  Node Sum(const std::vector<Node>& xs);
  Node MaxPool(const Node& x, int k, int stride, Pad pad);
  Node AvgPool(const Node& x, int k, int stride);  // 'valid'
  Node GlobalAvgPool(const Node& x);
  // Constant padding; channel padding only at the end.
  Node PadConst(const Node& x, int c_after, int top, int bottom, int left, int right, float value);
  // x flattened (must be [1, in, 1, 1]) times weights [in, out], plus bias if not empty.
  Node Fc(const Node& x, const std::string& weights, const std::vector<float>& bias);

 private:
  Node Add(Op op);
  bool Fail(absl::Status s);
  Node ConvImpl(const Node& x, const std::string& filters, bool depthwise,
                const std::vector<float>& bias, int stride, Pad pad,
                const std::vector<float>& out_scale);

  const TfjsWeights& weights_;
  NetDef def_;
  absl::Status status_;
};

}  // namespace rubi::faces::internal

#endif  // RUBI_MODELS_FACES_DNN_GRAPH_H_
