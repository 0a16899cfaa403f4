// CompiledNet on XNNPACK's subgraph API (net_backend.h). NHWC tensors; a ReLU / ReLU6 that is
// the only consumer of a conv, sum or fully connected output is folded into that op's output
// clamp (XNNPACK applies it inside the micro-kernel, saving a pass over the tensor). Runs on the
// calling thread (no thread pool): rubid scales with one pipeline worker per core instead.
// RunBatch runs up to kMaxBatch images through one runtime of that batch size (XNNPACK of 2022
// has static shapes, so each batch size gets its own runtime, built on first use; the converted
// weights are shared, XNNPACK's packed copy is per runtime).
#include <xnnpack.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <mutex>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "models/faces/net_backend.h"

namespace rubi::faces::internal {
namespace {

const char* StatusName(xnn_status s) {
  switch (s) {
    case xnn_status_success:
      return "success";
    case xnn_status_uninitialized:
      return "uninitialized";
    case xnn_status_invalid_parameter:
      return "invalid parameter";
    case xnn_status_invalid_state:
      return "invalid state";
    case xnn_status_unsupported_parameter:
      return "unsupported parameter";
    case xnn_status_unsupported_hardware:
      return "unsupported hardware";
    case xnn_status_out_of_memory:
      return "out of memory";
  }
  return "unknown status";
}

absl::Status Check(xnn_status s, const std::string& what) {
  if (s == xnn_status_success) return absl::OkStatus();
  return absl::InternalError(absl::StrCat("XNNPACK ", what, ": ", StatusName(s)));
}

absl::Status InitializeOnce() {
  static std::once_flag once;
  static xnn_status status = xnn_status_uninitialized;
  std::call_once(once, [] { status = xnn_initialize(nullptr); });
  return Check(status, "initialisation (does this CPU have SSE2?)");
}

bool Fusable(OpKind k) {
  return k == OpKind::kConv || k == OpKind::kDepthwise || k == OpKind::kSum || k == OpKind::kFc;
}

struct Range {
  float min = -INFINITY, max = INFINITY;
};

// One runtime of the net for a fixed batch size (XNNPACK 2022's subgraphs have static shapes).
struct BatchRuntime {
  ~BatchRuntime() {
    if (runtime != nullptr) xnn_delete_runtime(runtime);
  }
  int batch = 1;
  xnn_runtime_t runtime = nullptr;
  std::vector<float> input;                 // batch x h x w x 3 (+ XNN_EXTRA_BYTES)
  std::vector<std::vector<float>> outputs;  // per output: batch x h x w x c
};

class XnnpackNet : public CompiledNet {
 public:
  absl::Status Prepare(NetDef def, const std::vector<Node>& outputs);

  absl::StatusOr<std::vector<cv::Mat>> Run(const cv::Mat& rgb, const InputNorm& norm) override {
    auto outs = RunBatch({rgb}, norm);
    if (!outs.ok()) return outs.status();
    return std::move((*outs)[0]);
  }

  absl::StatusOr<std::vector<std::vector<cv::Mat>>> RunBatch(const std::vector<cv::Mat>& images,
                                                             const InputNorm& norm) override {
    std::vector<std::vector<cv::Mat>> result;
    result.reserve(images.size());
    for (size_t first = 0; first < images.size(); first += kMaxBatch) {
      const int n = static_cast<int>(std::min<size_t>(kMaxBatch, images.size() - first));
      auto rt = RuntimeFor(n);
      if (!rt.ok()) return rt.status();
      BatchRuntime& r = **rt;
      const size_t pixels = static_cast<size_t>(input_.h) * input_.w;
      for (int b = 0; b < n; ++b) {
        const cv::Mat& rgb = images[first + b];
        if (absl::Status s = CheckNetInput(input_, rgb); !s.ok()) return s;
        const cv::Mat dense = rgb.isContinuous() ? rgb : rgb.clone();
        const float* src = dense.ptr<float>();
        float* dst = r.input.data() + b * pixels * 3;
        for (size_t i = 0; i < pixels; ++i) {
          for (int c = 0; c < 3; ++c)
            dst[i * 3 + c] = (src[i * 3 + c] - norm.mean[c]) / norm.divisor;
        }
      }
      if (absl::Status s = Check(xnn_invoke_runtime(r.runtime), "inference"); !s.ok()) return s;
      for (int b = 0; b < n; ++b) {
        std::vector<cv::Mat> outs;
        for (size_t k = 0; k < output_shapes_.size(); ++k) {
          const Node& o = output_shapes_[k];
          cv::Mat m({1, o.c, o.h, o.w}, CV_32F);
          float* dst = m.ptr<float>();
          const size_t plane = static_cast<size_t>(o.h) * o.w;
          const float* nhwc = r.outputs[k].data() + b * plane * o.c;
          for (size_t p = 0; p < plane; ++p) {
            for (int c = 0; c < o.c; ++c) dst[c * plane + p] = nhwc[p * o.c + c];
          }
          outs.push_back(std::move(m));
        }
        result.push_back(std::move(outs));
      }
    }
    return result;
  }

 private:
  // Weights in XNNPACK's layouts, converted once and shared by every batch size's runtime.
  struct OpStatics {
    std::vector<size_t> filter_dims;
    std::vector<float> filter, bias;
  };

  absl::StatusOr<BatchRuntime*> RuntimeFor(int batch) {
    std::unique_ptr<BatchRuntime>& slot = runtimes_[batch - 1];
    if (slot == nullptr) {
      auto r = std::make_unique<BatchRuntime>();
      if (absl::Status s = MakeRuntime(batch, r.get()); !s.ok()) return s;
      slot = std::move(r);
    }
    return slot.get();
  }

  absl::Status MakeRuntime(int batch, BatchRuntime* r);

  NetDef def_;  // the ops without their weights (those live in statics_)
  Op input_;
  std::vector<Node> outputs_;
  std::vector<int> value_of_;
  std::vector<Range> range_;
  std::vector<OpStatics> statics_;
  std::vector<Node> output_shapes_;
  std::array<std::unique_ptr<BatchRuntime>, kMaxBatch> runtimes_;
};

absl::Status XnnpackNet::Prepare(NetDef def, const std::vector<Node>& outputs) {
  if (absl::Status s = InitializeOnce(); !s.ok()) return s;
  const size_t n_ops = def.ops.size();
  input_ = def.ops[0];
  outputs_ = outputs;
  std::vector<int> consumers(n_ops, 0);
  for (const Op& op : def.ops) {
    for (int in : op.inputs) ++consumers[in];
  }
  std::vector<bool> is_output(n_ops, false);
  for (const Node& n : outputs) is_output[n.id] = true;

  // value_of_[i]: the op whose tensor holds op i's result (itself, or its producer after a fold).
  value_of_.resize(n_ops);
  range_.assign(n_ops, Range{});
  for (size_t i = 0; i < n_ops; ++i) {
    value_of_[i] = static_cast<int>(i);
    const Op& op = def.ops[i];
    const bool relu = op.kind == OpKind::kLeakyRelu && op.value == 0.0f;
    if (!relu && op.kind != OpKind::kClamp) continue;
    const int p = op.inputs[0];
    if (value_of_[p] != p || !Fusable(def.ops[p].kind) || consumers[p] != 1 || is_output[p]) {
      continue;
    }
    value_of_[i] = p;
    range_[p].min = std::max(range_[p].min, op.value);
    range_[p].max = relu ? range_[p].max : std::min(range_[p].max, op.value2);
  }

  statics_.resize(n_ops);
  for (size_t i = 1; i < n_ops; ++i) {
    Op& op = def.ops[i];
    OpStatics& st = statics_[i];
    st.bias = std::move(op.bias);
    if (op.kind == OpKind::kConv) {
      const size_t kh = op.kernel_h, kw = op.kernel_w, oc = op.c;
      const size_t ic = op.weights.size() / (oc * kh * kw);
      st.filter.resize(op.weights.size());
      for (size_t o = 0; o < oc; ++o)
        for (size_t c = 0; c < ic; ++c)
          for (size_t y = 0; y < kh; ++y)
            for (size_t x = 0; x < kw; ++x)
              st.filter[((o * kh + y) * kw + x) * ic + c] =
                  op.weights[((o * ic + c) * kh + y) * kw + x];
      st.filter_dims = {oc, kh, kw, ic};
    } else if (op.kind == OpKind::kDepthwise) {
      const size_t kh = op.kernel_h, kw = op.kernel_w, ch = op.c;
      st.filter.resize(op.weights.size());
      for (size_t c = 0; c < ch; ++c)
        for (size_t y = 0; y < kh; ++y)
          for (size_t x = 0; x < kw; ++x)
            st.filter[(y * kw + x) * ch + c] = op.weights[(c * kh + y) * kw + x];
      st.filter_dims = {1, kh, kw, ch};
    } else if (op.kind == OpKind::kFc) {
      const size_t oc = op.c, ic = op.weights.size() / oc;
      st.filter = std::move(op.weights);
      st.filter_dims = {oc, ic};
    }
    op.weights = std::vector<float>();
    op.bias = std::vector<float>();
  }
  for (const Node& n : outputs) {
    const Op& op = def.ops[n.id];
    output_shapes_.push_back(Node{n.id, op.c, op.h, op.w});
  }
  def_ = std::move(def);
  auto first = RuntimeFor(1);
  return first.ok() ? absl::OkStatus() : first.status();
}

absl::Status XnnpackNet::MakeRuntime(int batch, BatchRuntime* r) {
  const size_t n_ops = def_.ops.size();
  r->batch = batch;
  xnn_subgraph_t sub = nullptr;
  const uint32_t n_external = static_cast<uint32_t>(1 + outputs_.size());
  if (absl::Status s = Check(xnn_create_subgraph(n_external, 0, &sub), "subgraph"); !s.ok()) {
    return s;
  }
  struct SubgraphDeleter {
    xnn_subgraph_t s;
    ~SubgraphDeleter() { xnn_delete_subgraph(s); }
  } deleter{sub};

  auto define = [&](int c, int h, int w, uint32_t external, uint32_t flags, uint32_t* id) {
    const size_t dims[4] = {static_cast<size_t>(batch), static_cast<size_t>(h),
                            static_cast<size_t>(w), static_cast<size_t>(c)};
    return Check(
        xnn_define_tensor_value(sub, xnn_datatype_fp32, 4, dims, nullptr, external, flags, id),
        "tensor");
  };
  auto define_static = [&](const std::vector<size_t>& dims, const std::vector<float>& data,
                           uint32_t* id) {
    return Check(xnn_define_tensor_value(sub, xnn_datatype_fp32, dims.size(), dims.data(),
                                         data.data(), XNN_INVALID_VALUE_ID, 0, id),
                 "weights");
  };

  std::vector<uint32_t> id(n_ops, XNN_INVALID_VALUE_ID);
  for (size_t i = 0; i < n_ops; ++i) {
    if (value_of_[i] != static_cast<int>(i)) continue;
    const Op& op = def_.ops[i];
    uint32_t external = XNN_INVALID_VALUE_ID, flags = 0;
    if (i == 0) {
      external = 0;
      flags = XNN_VALUE_FLAG_EXTERNAL_INPUT;
    }
    for (size_t k = 0; k < outputs_.size(); ++k) {
      if (value_of_[outputs_[k].id] == static_cast<int>(i)) {
        external = static_cast<uint32_t>(1 + k);
        flags |= XNN_VALUE_FLAG_EXTERNAL_OUTPUT;
      }
    }
    if (absl::Status s = define(op.c, op.h, op.w, external, flags, &id[i]); !s.ok()) return s;
  }

  for (size_t i = 1; i < n_ops; ++i) {
    const Op& op = def_.ops[i];
    if (value_of_[i] != static_cast<int>(i)) continue;  // folded into its producer
    const uint32_t in = id[value_of_[op.inputs[0]]], out = id[i];
    const float lo = range_[i].min, hi = range_[i].max;
    const std::string what = absl::StrCat("op ", i);
    const OpStatics& w = statics_[i];
    xnn_status st = xnn_status_success;
    uint32_t bias = XNN_INVALID_VALUE_ID, filter = XNN_INVALID_VALUE_ID;
    if (!w.bias.empty()) {
      if (absl::Status s = define_static({w.bias.size()}, w.bias, &bias); !s.ok()) return s;
    }
    if (!w.filter.empty()) {
      if (absl::Status s = define_static(w.filter_dims, w.filter, &filter); !s.ok()) return s;
    }
    switch (op.kind) {
      case OpKind::kConv: {
        const uint32_t ph = op.pad_h, pw = op.pad_w;
        st = xnn_define_convolution_2d(sub, ph, pw, ph, pw, op.kernel_h, op.kernel_w, op.stride,
                                       op.stride, 1, 1, 1, w.filter_dims[3], op.c, lo, hi, in,
                                       filter, bias, out, 0);
        break;
      }
      case OpKind::kDepthwise: {
        const uint32_t ph = op.pad_h, pw = op.pad_w;
        st = xnn_define_depthwise_convolution_2d(sub, ph, pw, ph, pw, op.kernel_h, op.kernel_w,
                                                 op.stride, op.stride, 1, 1, 1, op.c, lo, hi, in,
                                                 filter, bias, out, 0);
        break;
      }
      case OpKind::kLeakyRelu:
        st = op.value == 0.0f ? xnn_define_clamp(sub, 0.0f, INFINITY, in, out, 0)
                              : xnn_define_leaky_relu(sub, op.value, in, out, 0);
        break;
      case OpKind::kClamp:
        st = xnn_define_clamp(sub, op.value, op.value2, in, out, 0);
        break;
      case OpKind::kSum: {
        // A chain of binary adds; the last one writes the op's tensor with its clamp.
        uint32_t acc = in;
        for (size_t k = 1; k < op.inputs.size() && st == xnn_status_success; ++k) {
          const bool last = k + 1 == op.inputs.size();
          uint32_t dst = out;
          if (!last) {
            if (absl::Status s = define(op.c, op.h, op.w, XNN_INVALID_VALUE_ID, 0, &dst); !s.ok()) {
              return s;
            }
          }
          st = xnn_define_add2(sub, last ? lo : -INFINITY, last ? hi : INFINITY, acc,
                               id[value_of_[op.inputs[k]]], dst, 0);
          acc = dst;
        }
        break;
      }
      case OpKind::kMaxPool:
        st = xnn_define_max_pooling_2d(sub, 0, 0, 0, 0, op.kernel_h, op.kernel_w, op.stride,
                                       op.stride, 1, 1, -INFINITY, INFINITY, in, out, 0);
        break;
      case OpKind::kAvgPool:
        st = xnn_define_average_pooling_2d(sub, 0, 0, 0, 0, op.kernel_h, op.kernel_w, op.stride,
                                           op.stride, -INFINITY, INFINITY, in, out, 0);
        break;
      case OpKind::kGlobalAvgPool:
        st = xnn_define_global_average_pooling_2d(sub, -INFINITY, INFINITY, in, out, 0);
        break;
      case OpKind::kPad: {
        const size_t pre[4] = {0, static_cast<size_t>(op.pads[1]), static_cast<size_t>(op.pads[3]),
                               0};
        const size_t post[4] = {0, static_cast<size_t>(op.pads[2]), static_cast<size_t>(op.pads[4]),
                                static_cast<size_t>(op.pads[0])};
        st = xnn_define_static_constant_pad(sub, pre, post, op.value, in, out, 0);
        break;
      }
      case OpKind::kFc:
        st = xnn_define_fully_connected(sub, lo, hi, in, filter, bias, out, 0);
        break;
      case OpKind::kInput:
        return absl::InvalidArgumentError(absl::StrCat("op ", i, ": a second input"));
    }
    if (absl::Status s = Check(st, what); !s.ok()) return s;
  }

  if (absl::Status s = Check(xnn_create_runtime_v2(sub, nullptr, 0, &r->runtime), "runtime");
      !s.ok()) {
    return s;
  }
  // Buffers are sized once and never reallocated, so the runtime is set up once. XNNPACK may read
  // (never write) XNN_EXTRA_BYTES past the end of an input.
  r->input.assign(static_cast<size_t>(batch) * input_.h * input_.w * 3 + XNN_EXTRA_BYTES, 0.0f);
  std::vector<xnn_external_value> externals = {{0, r->input.data()}};
  r->outputs.reserve(output_shapes_.size());
  for (size_t k = 0; k < output_shapes_.size(); ++k) {
    const Node& o = output_shapes_[k];
    r->outputs.emplace_back(static_cast<size_t>(batch) * o.c * o.h * o.w, 0.0f);
    externals.push_back({static_cast<uint32_t>(1 + k), r->outputs.back().data()});
  }
  return Check(xnn_setup_runtime(r->runtime, externals.size(), externals.data()), "setup");
}

}  // namespace

absl::StatusOr<std::unique_ptr<CompiledNet>> CompileXnnpack(const NetDef& def,
                                                            const std::vector<Node>& outputs) {
  auto net = std::make_unique<XnnpackNet>();
  if (absl::Status s = net->Prepare(def, outputs); !s.ok()) return s;
  return std::unique_ptr<CompiledNet>(std::move(net));
}

}  // namespace rubi::faces::internal
