// ConvNet inference (im2col + one matrix product per convolution) and its
// model-file form.
#include "models/aor/cnn.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "models/common/npy.h"

namespace rubi::aor {
namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

std::string LayerKey(size_t i, const char* field) {
  return absl::StrCat("network.layers[", i, "]", field[0] ? "." : "", field);
}

absl::Status Bad(const std::string& file, const std::string& key, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(file, ": key '", key, "' ", what));
}

// The shape after `layer` applied to `in`; InvalidArgument naming the key.
absl::StatusOr<CnnShape> OutputShape(const CnnLayer& layer, size_t i, const CnnShape& in,
                                     bool flattened, const std::string& file) {
  switch (layer.type) {
    case CnnLayer::Type::kConv: {
      if (flattened) {
        return Bad(file, LayerKey(i, "type"),
                   "is conv after a dense layer; convolutions come first");
      }
      const int64_t k2 = static_cast<int64_t>(layer.kernel) * layer.kernel;
      if (layer.weight.cols() != in.channels * k2) {
        return Bad(file, LayerKey(i, "weight"),
                   absl::StrCat("has ", k2 > 0 ? layer.weight.cols() / k2 : 0,
                                " input channels but its input has ", in.channels,
                                " (from network.input and the layers before); the network "
                                "does not match its declared input"));
      }
      if (layer.bias.size() != layer.weight.rows()) {
        return Bad(file, LayerKey(i, "bias"),
                   absl::StrCat("has ", layer.bias.size(), " entries, weight has ",
                                layer.weight.rows(), " output channels"));
      }
      CnnShape out;
      out.channels = static_cast<int>(layer.weight.rows());
      out.height = (in.height + 2 * layer.padding - layer.kernel) / layer.stride + 1;
      out.width = (in.width + 2 * layer.padding - layer.kernel) / layer.stride + 1;
      if (in.height + 2 * layer.padding < layer.kernel ||
          in.width + 2 * layer.padding < layer.kernel) {
        return Bad(file, LayerKey(i, "weight"),
                   absl::StrCat("kernel ", layer.kernel, " is larger than its padded ", in.height,
                                "x", in.width, " input"));
      }
      return out;
    }
    case CnnLayer::Type::kMaxPool: {
      if (flattened) return Bad(file, LayerKey(i, "type"), "is maxpool after a dense layer");
      if (in.height < layer.pool || in.width < layer.pool) {
        return Bad(
            file, LayerKey(i, "size"),
            absl::StrCat(layer.pool, " is larger than its ", in.height, "x", in.width, " input"));
      }
      return CnnShape{in.channels, in.height / layer.pool, in.width / layer.pool};
    }
    case CnnLayer::Type::kDense: {
      if (layer.weight.cols() != in.size()) {
        return Bad(file, LayerKey(i, "weight"),
                   absl::StrCat("has ", layer.weight.cols(), " inputs but the layer before gives ",
                                in.size(), " (", in.channels, "x", in.height, "x", in.width,
                                "); the network does not match its declared input"));
      }
      if (layer.bias.size() != layer.weight.rows()) {
        return Bad(file, LayerKey(i, "bias"),
                   absl::StrCat("has ", layer.bias.size(), " entries, weight has ",
                                layer.weight.rows(), " outputs"));
      }
      return CnnShape{static_cast<int>(layer.weight.rows()), 1, 1};
    }
  }
  return absl::InternalError("unknown layer type");
}

// [in_c * k * k, oh * ow] patches of x (zero padding), PyTorch's weight order.
void Im2Col(const float* x, const CnnShape& in, const CnnLayer& l, const CnnShape& out,
            RowMatrix* cols) {
  const int k = l.kernel;
  cols->resize(static_cast<Eigen::Index>(in.channels) * k * k,
               static_cast<Eigen::Index>(out.height) * out.width);
  for (int c = 0; c < in.channels; ++c) {
    const float* plane = x + static_cast<size_t>(c) * in.height * in.width;
    for (int ky = 0; ky < k; ++ky) {
      for (int kx = 0; kx < k; ++kx) {
        float* row = cols->row((static_cast<Eigen::Index>(c) * k + ky) * k + kx).data();
        for (int oy = 0; oy < out.height; ++oy) {
          const int iy = oy * l.stride - l.padding + ky;
          float* dst = row + static_cast<size_t>(oy) * out.width;
          if (iy < 0 || iy >= in.height) {
            std::fill(dst, dst + out.width, 0.0f);
            continue;
          }
          const float* src = plane + static_cast<size_t>(iy) * in.width;
          for (int ox = 0; ox < out.width; ++ox) {
            const int ix = ox * l.stride - l.padding + kx;
            dst[ox] = (ix < 0 || ix >= in.width) ? 0.0f : src[ix];
          }
        }
      }
    }
  }
}

}  // namespace

int ConvNet::outputs() const {
  for (auto it = layers.rbegin(); it != layers.rend(); ++it) {
    if (it->type != CnnLayer::Type::kMaxPool) return static_cast<int>(it->weight.rows());
  }
  return 0;
}

absl::Status ConvNet::Validate(const std::string& where, int outputs) const {
  if (input.channels < 1 || input.channels > kCnnMaxChannels) {
    return Bad(where, "network.input.channels",
               absl::StrCat("is ", input.channels, "; must be 1 .. ", kCnnMaxChannels));
  }
  if (input.height < 1 || input.height > kCnnMaxSide || input.width < 1 ||
      input.width > kCnnMaxSide) {
    return Bad(
        where, "network.input",
        absl::StrCat("is ", input.height, "x", input.width, "; sides must be 1 .. ", kCnnMaxSide));
  }
  if (layers.empty() || layers.size() > static_cast<size_t>(kCnnMaxLayers)) {
    return Bad(where, "network.layers",
               absl::StrCat("has ", layers.size(), " layers; must be 1 .. ", kCnnMaxLayers));
  }
  CnnShape s = input;
  bool flattened = false;
  int64_t params = 0;
  for (size_t i = 0; i < layers.size(); ++i) {
    absl::StatusOr<CnnShape> next = OutputShape(layers[i], i, s, flattened, where);
    if (!next.ok()) return next.status();
    params += layers[i].weight.size() + layers[i].bias.size();
    if (params > kCnnMaxParameters) {
      return Bad(where, LayerKey(i, "weight"),
                 absl::StrCat("takes the network past ", kCnnMaxParameters, " parameters"));
    }
    if (next->channels > kCnnMaxChannels * 64 || next->size() <= 0) {
      return Bad(where, LayerKey(i, ""), "produces an empty or oversized output");
    }
    flattened |= layers[i].type == CnnLayer::Type::kDense;
    s = *next;
  }
  if (layers.back().type != CnnLayer::Type::kDense) {
    return Bad(where, LayerKey(layers.size() - 1, "type"),
               "must be dense: the last layer gives one logit per label");
  }
  if (s.size() != outputs) {
    return Bad(
        where, LayerKey(layers.size() - 1, "weight"),
        absl::StrCat("gives ", s.size(), " outputs but the classifier has ", outputs, " labels"));
  }
  return absl::OkStatus();
}

absl::StatusOr<Eigen::VectorXf> ConvNet::Forward(std::span<const float> x) const {
  if (static_cast<int64_t>(x.size()) != input.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("network input has ", x.size(), " values; expected ", input.size(), " (",
                     input.channels, "x", input.height, "x", input.width, ")"));
  }
  Eigen::VectorXf cur = Eigen::Map<const Eigen::VectorXf>(x.data(), x.size());
  CnnShape s = input;
  RowMatrix cols;
  for (const CnnLayer& l : layers) {
    switch (l.type) {
      case CnnLayer::Type::kConv: {
        CnnShape o{static_cast<int>(l.weight.rows()),
                   (s.height + 2 * l.padding - l.kernel) / l.stride + 1,
                   (s.width + 2 * l.padding - l.kernel) / l.stride + 1};
        Im2Col(cur.data(), s, l, o, &cols);
        RowMatrix y = l.weight * cols;  // [out_c, oh * ow]
        y.colwise() += l.bias;
        if (l.relu) y = y.cwiseMax(0.0f);
        cur = Eigen::Map<const Eigen::VectorXf>(y.data(), y.size());
        s = o;
        break;
      }
      case CnnLayer::Type::kMaxPool: {
        const int p = l.pool;
        CnnShape o{s.channels, s.height / p, s.width / p};
        Eigen::VectorXf y(o.size());
        for (int c = 0; c < s.channels; ++c) {
          const float* plane = cur.data() + static_cast<size_t>(c) * s.height * s.width;
          for (int oy = 0; oy < o.height; ++oy) {
            for (int ox = 0; ox < o.width; ++ox) {
              float m = -std::numeric_limits<float>::infinity();
              for (int dy = 0; dy < p; ++dy) {
                const float* r = plane + static_cast<size_t>(oy * p + dy) * s.width + ox * p;
                for (int dx = 0; dx < p; ++dx) m = std::max(m, r[dx]);
              }
              y[(static_cast<Eigen::Index>(c) * o.height + oy) * o.width + ox] = m;
            }
          }
        }
        cur = std::move(y);
        s = o;
        break;
      }
      case CnnLayer::Type::kDense: {
        Eigen::VectorXf y = l.weight * cur + l.bias;
        if (l.relu) y = y.cwiseMax(0.0f);
        cur = std::move(y);
        s = CnnShape{static_cast<int>(cur.size()), 1, 1};
        break;
      }
    }
  }
  return cur;
}

absl::StatusOr<ConvNet> ParseConvNet(const nlohmann::json& j, const std::filesystem::path& dir,
                                     const std::string& file, int outputs) {
  using nlohmann::json;
  if (!j.is_object()) return Bad(file, "network", "must be an object");
  ConvNet net;
  auto get_int = [&](const json& obj, const char* name, const std::string& key, bool required,
                     int fallback, int lo, int hi) -> absl::StatusOr<int> {
    auto it = obj.find(name);
    if (it == obj.end()) {
      if (required) return Bad(file, key, "is missing");
      return fallback;
    }
    if (!it->is_number_integer()) return Bad(file, key, "must be an integer");
    const int64_t v = it->get<int64_t>();
    if (v < lo || v > hi)
      return Bad(file, key, absl::StrCat("is ", v, "; must be ", lo, " .. ", hi));
    return static_cast<int>(v);
  };
  auto in = j.find("input");
  if (in == j.end() || !in->is_object()) {
    return Bad(file, "network.input", "is missing (an object with channels, height, width)");
  }
  for (auto [name, field] :
       {std::pair{"channels", &net.input.channels}, std::pair{"height", &net.input.height},
        std::pair{"width", &net.input.width}}) {
    absl::StatusOr<int> v =
        get_int(*in, name, absl::StrCat("network.input.", name), true, 0, 1,
                std::string(name) == "channels" ? kCnnMaxChannels : kCnnMaxSide);
    if (!v.ok()) return v.status();
    *field = *v;
  }
  auto layers = j.find("layers");
  if (layers == j.end() || !layers->is_array()) {
    return Bad(file, "network.layers", "is missing (an array of layers)");
  }
  if (layers->empty() || layers->size() > static_cast<size_t>(kCnnMaxLayers)) {
    return Bad(file, "network.layers",
               absl::StrCat("has ", layers->size(), " layers; must be 1 .. ", kCnnMaxLayers));
  }
  for (size_t i = 0; i < layers->size(); ++i) {
    const json& lj = (*layers)[i];
    if (!lj.is_object()) return Bad(file, LayerKey(i, ""), "must be an object");
    CnnLayer l;
    auto str_field = [&](const char* name, const char* fallback) {
      auto it = lj.find(name);
      return it != lj.end() && it->is_string() ? it->get<std::string>() : std::string(fallback);
    };
    const std::string type = str_field("type", "");
    if (type == "maxpool") {
      l.type = CnnLayer::Type::kMaxPool;
      absl::StatusOr<int> p = get_int(lj, "size", LayerKey(i, "size"), false, 2, 1, kCnnMaxSide);
      if (!p.ok()) return p.status();
      l.pool = *p;
      net.layers.push_back(std::move(l));
      continue;
    }
    if (type != "conv" && type != "dense") {
      return Bad(file, LayerKey(i, "type"), "must be \"conv\", \"maxpool\" or \"dense\"");
    }
    l.type = type == "conv" ? CnnLayer::Type::kConv : CnnLayer::Type::kDense;
    const std::string act = str_field("activation", "linear");
    if (act != "relu" && act != "linear") {
      return Bad(file, LayerKey(i, "activation"), "must be \"relu\" or \"linear\"");
    }
    l.relu = act == "relu";
    NpyArray arrays[2];
    const char* fields[2] = {"weight", "bias"};
    for (int f = 0; f < 2; ++f) {
      const std::string key = LayerKey(i, fields[f]);
      auto it = lj.find(fields[f]);
      if (it == lj.end() || !it->is_string()) {
        return Bad(file, key, "is missing (an array file name)");
      }
      const std::string name = it->get<std::string>();
      if (name.empty() || name.find('/') != std::string::npos || name == "." || name == "..") {
        return Bad(file, key, "must be a plain file name inside the model directory");
      }
      absl::StatusOr<NpyArray> a = ReadNpy(dir / name);
      if (!a.ok()) {
        return absl::Status(a.status().code(),
                            absl::StrCat(file, ": key '", key, "': ", a.status().message()));
      }
      for (double v : a->data) {
        if (!std::isfinite(v)) return Bad(file, key, absl::StrCat("(", name, ") holds NaN or Inf"));
      }
      arrays[f] = *std::move(a);
    }
    const auto& ws = arrays[0].shape;
    const size_t want_rank = l.type == CnnLayer::Type::kConv ? 4 : 2;
    if (ws.size() != want_rank) {
      return Bad(file, LayerKey(i, "weight"),
                 absl::StrCat("has rank ", ws.size(), "; a ", type, " weight is ",
                              want_rank == 4 ? "[out, in, k, k]" : "[out, in]"));
    }
    if (arrays[1].shape.size() != 1) return Bad(file, LayerKey(i, "bias"), "must have rank 1");
    if (l.type == CnnLayer::Type::kConv) {
      if (ws[2] != ws[3] || ws[2] < 1 || ws[2] > kCnnMaxKernel) {
        return Bad(file, LayerKey(i, "weight"),
                   absl::StrCat("kernel is ", ws[2], "x", ws[3], "; must be square, 1 .. ",
                                kCnnMaxKernel));
      }
      l.kernel = static_cast<int>(ws[2]);
      absl::StatusOr<int> st = get_int(lj, "stride", LayerKey(i, "stride"), false, 1, 1, 8);
      if (!st.ok()) return st.status();
      absl::StatusOr<int> pd =
          get_int(lj, "padding", LayerKey(i, "padding"), false, 0, 0, kCnnMaxKernel);
      if (!pd.ok()) return pd.status();
      l.stride = *st;
      l.padding = *pd;
    }
    const int64_t rows = ws[0];
    const int64_t cols = arrays[0].size() / std::max<int64_t>(rows, 1);
    if (rows < 1 || cols < 1 || rows * cols > kCnnMaxParameters) {
      return Bad(file, LayerKey(i, "weight"), "is empty or too large");
    }
    l.weight = Eigen::Map<const Eigen::Matrix<double, -1, -1, Eigen::RowMajor>>(
                   arrays[0].data.data(), rows, cols)
                   .cast<float>();
    l.bias =
        Eigen::Map<const Eigen::VectorXd>(arrays[1].data.data(), arrays[1].shape[0]).cast<float>();
    net.layers.push_back(std::move(l));
  }
  if (absl::Status s = net.Validate(file, outputs); !s.ok()) return s;
  return net;
}

absl::StatusOr<nlohmann::json> SaveConvNet(const ConvNet& net, const std::filesystem::path& dir,
                                           const std::string& prefix) {
  if (absl::Status s = net.Validate("network", net.outputs()); !s.ok()) return s;
  nlohmann::json layers = nlohmann::json::array();
  for (size_t i = 0; i < net.layers.size(); ++i) {
    const CnnLayer& l = net.layers[i];
    if (l.type == CnnLayer::Type::kMaxPool) {
      layers.push_back({{"type", "maxpool"}, {"size", l.pool}});
      continue;
    }
    NpyArray w, b;
    if (l.type == CnnLayer::Type::kConv) {
      w.shape = {l.weight.rows(), l.weight.cols() / (l.kernel * l.kernel), l.kernel, l.kernel};
    } else {
      w.shape = {l.weight.rows(), l.weight.cols()};
    }
    w.data.assign(l.weight.data(), l.weight.data() + l.weight.size());
    b.shape = {l.bias.size()};
    b.data.assign(l.bias.data(), l.bias.data() + l.bias.size());
    const std::string wf = absl::StrCat(prefix, "l", i, "_weight.npy");
    const std::string bf = absl::StrCat(prefix, "l", i, "_bias.npy");
    if (absl::Status s = WriteNpy(dir / wf, w); !s.ok()) return s;
    if (absl::Status s = WriteNpy(dir / bf, b); !s.ok()) return s;
    nlohmann::json lj = {{"type", l.type == CnnLayer::Type::kConv ? "conv" : "dense"},
                         {"weight", wf},
                         {"bias", bf},
                         {"activation", l.relu ? "relu" : "linear"}};
    if (l.type == CnnLayer::Type::kConv) {
      lj["stride"] = l.stride;
      lj["padding"] = l.padding;
    }
    layers.push_back(std::move(lj));
  }
  return nlohmann::json{{"input",
                         {{"channels", net.input.channels},
                          {"height", net.input.height},
                          {"width", net.input.width}}},
                        {"layers", std::move(layers)}};
}

}  // namespace rubi::aor
