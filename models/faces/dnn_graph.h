// Internal to rubi_faces: builds cv::dnn graphs layer by layer from TensorFlow.js weights.
//
// Why addLayer/connect rather than an in-memory ONNX file: OpenCV 4.6 has no ONNX writer, so an
// ONNX route would need a hand-written protobuf serialiser plus a round trip through the ONNX
// importer's own op translation; addLayer uses the dnn layers directly, dequantised weights go
// straight into the layer blobs, and every TF->OpenCV convention (filter layout, 'same' padding)
// is decided in one place - here.
//
// Conventions handled here:
// - TF filters [kh, kw, in, out] -> OpenCV [out, in, kh, kw]; depthwise [kh, kw, C, 1] ->
//   [C, 1, kh, kw] with group = C.
// - TF 'same' padding is computed from the tracked spatial size. When it is asymmetric (stride 2
//   on even sizes pads one pixel at the bottom/right only) an explicit Padding layer goes in front
//   and the conv/pool itself gets pad 0, because OpenCV 4.6 rejects asymmetric conv padding and a
//   symmetric pad=1 is silently wrong.
// - Pooling always uses ceil_mode=false with explicit padding, to be independent of OpenCV's
//   ceil-mode default.
// Errors are sticky: the first failure (missing tensor, wrong shape) is kept in status() and later
// calls are no-ops, so network code reads as a plain list of layers.
#ifndef RUBI_MODELS_FACES_DNN_GRAPH_H_
#define RUBI_MODELS_FACES_DNN_GRAPH_H_

#include <opencv2/dnn.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "models/faces/tfjs_weights.h"

namespace rubi::faces::internal {

struct Node {
  int id = 0;  // 0 = the network input
  std::string name;
  int c = 0, h = 0, w = 0;
};

enum class Pad { kSame, kValid };

class GraphBuilder {
 public:
  GraphBuilder(const TfjsWeights& weights, cv::dnn::Net& net, int channels, int height, int width);

  Node input() const { return input_; }
  const absl::Status& status() const { return status_; }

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
  Node Add(const std::string& type, cv::dnn::LayerParams& params, const std::vector<Node>& inputs,
           int c, int h, int w);
  bool Fail(absl::Status s);
  Node ConvImpl(const Node& x, const std::string& filters, bool depthwise,
                const std::vector<float>& bias, int stride, Pad pad,
                const std::vector<float>& out_scale);

  const TfjsWeights& weights_;
  cv::dnn::Net& net_;
  Node input_;
  absl::Status status_;
  int counter_ = 0;
};

// Feeds `blob` (NCHW float) and returns the named outputs; cv::Exception becomes Internal.
absl::StatusOr<std::vector<cv::Mat>> ForwardNet(cv::dnn::Net& net, const cv::Mat& blob,
                                                const std::vector<std::string>& outputs);

}  // namespace rubi::faces::internal

#endif  // RUBI_MODELS_FACES_DNN_GRAPH_H_
