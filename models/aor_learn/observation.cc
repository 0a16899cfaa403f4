// Image features, PCA, logistic regression, temperature and their files.
#include "models/aor_learn/observation.h"

#include <algorithm>
#include <cmath>
#include <fstream>

#include "Eigen/Eigenvalues"
#include "absl/strings/str_cat.h"
#include "models/common/npy.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgproc.hpp"
#include "opencv2/objdetect.hpp"

namespace rubi::aor::learn {
namespace {

constexpr char kFile[] = "observation_classifier.json";

NpyArray ToNpy(const Eigen::MatrixXf& m) {
  NpyArray a;
  a.shape = {m.rows(), m.cols()};
  a.data.resize(m.size());
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) a.data[r * m.cols() + c] = m(r, c);
  return a;
}
NpyArray ToNpy(const Eigen::VectorXf& v) {
  NpyArray a;
  a.shape = {v.size()};
  a.data.assign(v.data(), v.data() + v.size());
  return a;
}

}  // namespace

absl::StatusOr<Eigen::VectorXf> ImageFeatures(const cv::Mat& bgr, std::optional<cv::Rect> box) {
  if (bgr.empty()) return absl::InvalidArgumentError("image is empty");
  cv::Rect r(0, 0, bgr.cols, bgr.rows);
  if (box) {
    r = *box & r;
    if (r.width < 4 || r.height < 4) {
      return absl::InvalidArgumentError(absl::StrCat(
          "bounding box ", box->x, ",", box->y, " ", box->width, "x", box->height,
          " does not overlap the ", bgr.cols, "x", bgr.rows, " image by at least 4x4 pixels"));
    }
  }
  cv::Mat grey;
  if (bgr.channels() == 3) {
    cv::cvtColor(bgr(r), grey, cv::COLOR_BGR2GRAY);
  } else if (bgr.channels() == 1) {
    grey = bgr(r).clone();
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("image has ", bgr.channels(), " channels; need 1 (grey) or 3 (BGR)"));
  }
  if (grey.depth() != CV_8U) return absl::InvalidArgumentError("image must be 8-bit");
  cv::Mat crop;
  cv::resize(grey, crop, cv::Size(kCropSize, kCropSize), 0, 0, cv::INTER_AREA);
  cv::HOGDescriptor hog(cv::Size(kCropSize, kCropSize), cv::Size(16, 16), cv::Size(8, 8),
                        cv::Size(8, 8), 9);
  std::vector<float> h;
  hog.compute(crop, h);
  cv::Mat thumb;
  cv::resize(crop, thumb, cv::Size(8, 8), 0, 0, cv::INTER_AREA);
  Eigen::VectorXf f(h.size() + 64);
  for (size_t i = 0; i < h.size(); ++i) f[i] = h[i];
  for (int i = 0; i < 64; ++i) f[h.size() + i] = thumb.at<uint8_t>(i / 8, i % 8) / 255.0f;
  for (int i = 0; i < f.size(); ++i) {
    if (!std::isfinite(f[i])) return absl::InternalError("NaN feature (degenerate image)");
  }
  return f;
}

Eigen::MatrixXf Pca::Apply(const Eigen::MatrixXf& x) const {
  return (x.rowwise() - mean.transpose()) * projection.transpose();
}

Pca FitPca(const Eigen::MatrixXf& x, int components, int max_rows) {
  Pca p;
  p.mean = x.colwise().mean().transpose();
  const int n = static_cast<int>(x.rows());
  const int m = std::min(n, max_rows);
  Eigen::MatrixXd xs(m, x.cols());
  for (int i = 0; i < m; ++i) {
    const int row = static_cast<int>(static_cast<int64_t>(i) * n / m);
    xs.row(i) = (x.row(row) - p.mean.transpose()).cast<double>();
  }
  const Eigen::MatrixXd cov = (xs.transpose() * xs) / std::max(1, m - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(cov);
  const int d = static_cast<int>(x.cols());
  const int k = std::min(components, d);
  p.projection.resize(k, d);
  for (int i = 0; i < k; ++i) {
    const int col = d - 1 - i;  // eigenvalues ascend
    const double scale = 1.0 / std::sqrt(std::max(es.eigenvalues()[col], 1e-8));
    p.projection.row(i) = (es.eigenvectors().col(col) * scale).cast<float>().transpose();
  }
  return p;
}

Eigen::MatrixXf LogReg::Logits(const Eigen::MatrixXf& z) const {
  return (z * weight.transpose()).rowwise() + bias.transpose();
}

Eigen::MatrixXf Softmax(const Eigen::MatrixXf& logits, double t) {
  Eigen::MatrixXf p = logits / static_cast<float>(t);
  for (int i = 0; i < p.rows(); ++i) {
    p.row(i).array() -= p.row(i).maxCoeff();
    p.row(i) = p.row(i).array().exp();
    p.row(i) /= p.row(i).sum();
  }
  return p;
}

double LogRegLoss(const LogReg& m, const Eigen::MatrixXf& z, const std::vector<int>& y,
                  const std::vector<float>& w, double l2, LogReg* grad) {
  const Eigen::MatrixXf p = Softmax(m.Logits(z), 1.0);
  const int n = static_cast<int>(z.rows());
  double wsum = 0, loss = 0;
  Eigen::MatrixXf d = p;  // dLoss/dlogits
  for (int i = 0; i < n; ++i) {
    const float wi = w.empty() ? 1.0f : w[i];
    wsum += wi;
    loss -= wi * std::log(std::max(p(i, y[i]), 1e-30f));
    d(i, y[i]) -= 1.0f;
    d.row(i) *= wi;
  }
  wsum = std::max(wsum, 1e-12);
  loss = loss / wsum + 0.5 * l2 * m.weight.squaredNorm();
  if (grad) {
    grad->weight =
        (d.transpose() * z) / static_cast<float>(wsum) + static_cast<float>(l2) * m.weight;
    grad->bias = d.colwise().sum().transpose() / static_cast<float>(wsum);
  }
  return loss;
}

LogReg TrainLogReg(const Eigen::MatrixXf& z, const std::vector<int>& y, int num_classes,
                   const std::vector<float>& w, const LogRegOptions& o) {
  LogReg m, v, g;
  m.weight = Eigen::MatrixXf::Zero(num_classes, z.cols());
  m.bias = Eigen::VectorXf::Zero(num_classes);
  v = m;
  const float lr = static_cast<float>(o.learning_rate), mu = 0.9f;
  for (int it = 0; it < o.iterations; ++it) {
    LogReg look = m;
    look.weight += mu * v.weight;
    look.bias += mu * v.bias;
    LogRegLoss(look, z, y, w, o.l2, &g);
    v.weight = mu * v.weight - lr * g.weight;
    v.bias = mu * v.bias - lr * g.bias;
    m.weight += v.weight;
    m.bias += v.bias;
  }
  return m;
}

double MeanNll(const Eigen::MatrixXf& logits, const std::vector<int>& y, double t) {
  const Eigen::MatrixXf p = Softmax(logits, t);
  double s = 0;
  for (int i = 0; i < p.rows(); ++i)
    s -= std::log(std::max(static_cast<double>(p(i, y[i])), 1e-30));
  return s / std::max<int64_t>(1, p.rows());
}

double FitTemperature(const Eigen::MatrixXf& logits, const std::vector<int>& y) {
  double a = -3, b = 3;
  const double g = (std::sqrt(5.0) - 1) / 2;
  double c = b - g * (b - a), d = a + g * (b - a);
  double fc = MeanNll(logits, y, std::exp(c)), fd = MeanNll(logits, y, std::exp(d));
  for (int i = 0; i < 60; ++i) {
    if (fc < fd) {
      b = d, d = c, fd = fc, c = b - g * (b - a), fc = MeanNll(logits, y, std::exp(c));
    } else {
      a = c, c = d, fc = fd, d = a + g * (b - a), fd = MeanNll(logits, y, std::exp(d));
    }
  }
  return std::exp((a + b) / 2);
}

Eigen::MatrixXf ClassNormalised(const Eigen::MatrixXf& probs, const Eigen::VectorXf& class_mass) {
  Eigen::MatrixXf l = probs;
  for (int c = 0; c < l.cols(); ++c) l.col(c) /= std::max(class_mass[c], 1e-12f);
  for (int i = 0; i < l.rows(); ++i) l.row(i) /= l.row(i).sum();
  return l;
}

Eigen::MatrixXf ObservationClassifier::Beliefs(const Eigen::MatrixXf& features) const {
  return ClassNormalised(Softmax(lr.Logits(pca.Apply(features)), temperature), class_mass);
}

absl::Status SaveObservationClassifier(const ObservationClassifier& c,
                                       const std::filesystem::path& dir) {
  struct Item {
    const char* key;
    const char* file;
    NpyArray a;
  };
  std::vector<Item> items = {{"pca_mean", "obs_pca_mean.npy", ToNpy(c.pca.mean)},
                             {"pca_projection", "obs_pca_projection.npy", ToNpy(c.pca.projection)},
                             {"lr_weight", "obs_lr_weight.npy", ToNpy(c.lr.weight)},
                             {"lr_bias", "obs_lr_bias.npy", ToNpy(c.lr.bias)},
                             {"class_mass", "obs_class_mass.npy", ToNpy(c.class_mass)}};
  nlohmann::json j{{"format", "rubi.observation_classifier"},
                   {"version", 1},
                   {"labels", c.labels},
                   {"crop_size", kCropSize},
                   {"features", "hog64+thumb8"},
                   {"temperature", c.temperature}};
  for (auto& it : items) {
    absl::Status st = WriteNpy(dir / it.file, it.a);
    if (!st.ok()) return st;
    j[it.key] = it.file;
  }
  std::ofstream out(dir / kFile);
  out << j.dump(2) << "\n";
  if (!out) return absl::InternalError(absl::StrCat((dir / kFile).string(), ": write failed"));
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ObservationModelRuntime>> ObservationModelRuntime::Create(
    const std::filesystem::path& model_dir) {
  const auto file = model_dir / kFile;
  std::ifstream in(file);
  if (!in) return absl::NotFoundError(absl::StrCat(file.string(), ": no image classifier"));
  auto rt = std::unique_ptr<ObservationModelRuntime>(new ObservationModelRuntime());
  ObservationClassifier& c = rt->c_;
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    if (j.is_object() && j.value("features", "") == "cnn") {
      absl::Status st = rt->LoadCnn(j, model_dir);
      if (!st.ok()) return st;
      return rt;
    }
    if (j.value("format", "") != "rubi.observation_classifier" || j.value("version", 0) != 1) {
      return absl::InvalidArgumentError(
          absl::StrCat(file.string(), ": not a rubi.observation_classifier version 1 file"));
    }
    c.labels = j.at("labels").get<std::vector<std::string>>();
    c.temperature = j.at("temperature").get<double>();
    if (!(c.temperature > 0) || !std::isfinite(c.temperature)) {
      return absl::InvalidArgumentError(absl::StrCat(file.string(), ": temperature must be > 0"));
    }
    auto load = [&](const char* key, int rank) -> absl::StatusOr<NpyArray> {
      const std::string name = j.at(key).get<std::string>();
      if (name.find('/') != std::string::npos) {
        return absl::InvalidArgumentError(
            absl::StrCat(file.string(), ": ", key, " must be a file name"));
      }
      absl::StatusOr<NpyArray> a = ReadNpy(model_dir / name);
      if (!a.ok()) return a.status();
      if (static_cast<int>(a->shape.size()) != rank) {
        return absl::InvalidArgumentError(absl::StrCat((model_dir / name).string(), ": rank ",
                                                       a->shape.size(), ", expected ", rank));
      }
      for (double v : a->data) {
        if (!std::isfinite(v)) {
          return absl::InvalidArgumentError(
              absl::StrCat((model_dir / name).string(), ": NaN or Inf"));
        }
      }
      return a;
    };
    auto mean = load("pca_mean", 1);
    auto proj = load("pca_projection", 2);
    auto w = load("lr_weight", 2);
    auto b = load("lr_bias", 1);
    auto mass = load("class_mass", 1);
    for (auto* s : {&mean, &proj, &w, &b, &mass}) {
      if (!s->ok()) return s->status();
    }
    const int64_t C = static_cast<int64_t>(c.labels.size());
    const int64_t D = mean->shape[0], K = proj->shape[0];
    if (proj->shape[1] != D || w->shape[0] != C || w->shape[1] != K || b->shape[0] != C ||
        mass->shape[0] != C) {
      return absl::InvalidArgumentError(
          absl::StrCat(file.string(),
                       ": array shapes disagree (need pca_mean [D], pca_projection [K, D], "
                       "lr_weight [C, K], lr_bias [C], class_mass [C] with C = ",
                       C, " labels)"));
    }
    c.pca.mean = Eigen::Map<const Eigen::VectorXd>(mean->data.data(), D).cast<float>();
    c.pca.projection =
        Eigen::Map<const Eigen::Matrix<double, -1, -1, Eigen::RowMajor>>(proj->data.data(), K, D)
            .cast<float>();
    c.lr.weight =
        Eigen::Map<const Eigen::Matrix<double, -1, -1, Eigen::RowMajor>>(w->data.data(), C, K)
            .cast<float>();
    c.lr.bias = Eigen::Map<const Eigen::VectorXd>(b->data.data(), C).cast<float>();
    c.class_mass = Eigen::Map<const Eigen::VectorXd>(mass->data.data(), C).cast<float>();
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(file.string(), ": malformed: ", e.what()));
  }
  return rt;
}

absl::StatusOr<std::vector<float>> CnnCrop(const cv::Mat& bgr, std::optional<cv::Rect> box,
                                           const CnnShape& input) {
  if (bgr.empty()) return absl::InvalidArgumentError("image is empty");
  if (bgr.depth() != CV_8U) return absl::InvalidArgumentError("image must be 8-bit");
  if (bgr.channels() != 1 && bgr.channels() != 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("image has ", bgr.channels(), " channels; need 1 (grey) or 3 (BGR)"));
  }
  if (input.channels != 1 && input.channels != 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("network input has ", input.channels, " channels; images give 1 or 3"));
  }
  cv::Rect r(0, 0, bgr.cols, bgr.rows);
  if (box) {
    r = *box & r;
    if (r.width < 4 || r.height < 4) {
      return absl::InvalidArgumentError(absl::StrCat(
          "bounding box ", box->x, ",", box->y, " ", box->width, "x", box->height,
          " does not overlap the ", bgr.cols, "x", bgr.rows, " image by at least 4x4 pixels"));
    }
  }
  cv::Mat src;
  if (input.channels == 1) {
    if (bgr.channels() == 3) {
      cv::cvtColor(bgr(r), src, cv::COLOR_BGR2GRAY);
    } else {
      src = bgr(r);
    }
  } else if (bgr.channels() == 1) {
    cv::cvtColor(bgr(r), src, cv::COLOR_GRAY2BGR);
  } else {
    src = bgr(r);
  }
  cv::Mat crop;
  cv::resize(src, crop, cv::Size(input.width, input.height), 0, 0, cv::INTER_AREA);
  std::vector<float> out(static_cast<size_t>(input.size()));
  const size_t plane = static_cast<size_t>(input.height) * input.width;
  for (int y = 0; y < input.height; ++y) {
    const uint8_t* row = crop.ptr<uint8_t>(y);
    for (int x = 0; x < input.width; ++x) {
      for (int ch = 0; ch < input.channels; ++ch) {
        out[ch * plane + static_cast<size_t>(y) * input.width + x] =
            row[x * input.channels + ch] / 255.0f;
      }
    }
  }
  return out;
}

absl::Status SaveCnnClassifier(const std::vector<std::string>& labels, const ConvNet& net,
                               double temperature, const std::filesystem::path& dir) {
  if (static_cast<int>(labels.size()) != net.outputs()) {
    return absl::InvalidArgumentError(
        absl::StrCat("network has ", net.outputs(), " outputs for ", labels.size(), " labels"));
  }
  absl::StatusOr<nlohmann::json> network = SaveConvNet(net, dir, "obs_cnn_");
  if (!network.ok()) return network.status();
  nlohmann::json j{{"format", "rubi.observation_classifier"},
                   {"version", 1},
                   {"features", "cnn"},
                   {"labels", labels},
                   {"temperature", temperature},
                   {"network", *network}};
  std::ofstream out(dir / kFile);
  out << j.dump(2) << "\n";
  if (!out) return absl::InternalError(absl::StrCat((dir / kFile).string(), ": write failed"));
  return absl::OkStatus();
}

absl::Status ObservationModelRuntime::LoadCnn(const nlohmann::json& j,
                                              const std::filesystem::path& model_dir) {
  const std::string file = (model_dir / kFile).string();
  if (j.value("format", "") != "rubi.observation_classifier" || j.value("version", 0) != 1) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": not a rubi.observation_classifier version 1 file"));
  }
  auto labels = j.find("labels");
  if (labels == j.end() || !labels->is_array() || labels->empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": key 'labels' is missing (a non-empty array of label names)"));
  }
  for (const auto& l : *labels) {
    if (!l.is_string()) {
      return absl::InvalidArgumentError(absl::StrCat(file, ": key 'labels' must hold strings"));
    }
    c_.labels.push_back(l.get<std::string>());
  }
  auto t = j.find("temperature");
  if (t != j.end()) {
    if (!t->is_number() || !(t->get<double>() > 0) || !std::isfinite(t->get<double>())) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": key 'temperature' must be a number > 0"));
    }
    cnn_temperature_ = t->get<double>();
  }
  auto network = j.find("network");
  if (network == j.end()) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": key 'network' is missing; \"features\": \"cnn\" needs the network object"));
  }
  absl::StatusOr<ConvNet> net =
      ParseConvNet(*network, model_dir, file, static_cast<int>(c_.labels.size()));
  if (!net.ok()) return net.status();
  if (net->input.channels != 1 && net->input.channels != 3) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": key 'network.input.channels' is ", net->input.channels,
                     "; an image network reads 1 (grey) or 3 (BGR) channels"));
  }
  cnn_ = *std::move(net);
  return absl::OkStatus();
}

absl::StatusOr<std::vector<float>> ObservationModelRuntime::BeliefFromImage(
    const cv::Mat& bgr, std::optional<cv::Rect> box) const {
  if (cnn_) {
    absl::StatusOr<std::vector<float>> x = CnnCrop(bgr, box, cnn_->input);
    if (!x.ok()) return x.status();
    absl::StatusOr<Eigen::VectorXf> logits = cnn_->Forward(*x);
    if (!logits.ok()) return logits.status();
    Eigen::ArrayXf z = logits->array() / static_cast<float>(cnn_temperature_);
    z = (z - z.maxCoeff()).exp();
    z /= z.sum();
    return std::vector<float>(z.data(), z.data() + z.size());
  }
  absl::StatusOr<Eigen::VectorXf> f = ImageFeatures(bgr, box);
  if (!f.ok()) return f.status();
  if (f->size() != c_.pca.mean.size()) {
    return absl::InternalError(
        absl::StrCat("feature length ", f->size(), " != model's ", c_.pca.mean.size()));
  }
  const Eigen::MatrixXf b = c_.Beliefs(f->transpose());
  return std::vector<float>(b.data(), b.data() + b.size());
}

}  // namespace rubi::aor::learn
