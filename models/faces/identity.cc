// TrainIdentityClassifier and its building blocks (identity.h).
#include "models/faces/identity.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <map>
#include <memory>
#include <optional>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace rubi::faces {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// Distances of a feature to every class, lower = more alike.
class Scorer {
 public:
  virtual ~Scorer() = default;
  virtual VectorXd Distances(const VectorXd& x) const = 0;
};

class MeanScorer : public Scorer {
 public:
  // `project` is optional (classic one-person case: distances in PCA space).
  MeanScorer(MatrixXd means, std::optional<Pca> project)
      : means_(std::move(means)), project_(std::move(project)) {}
  VectorXd Distances(const VectorXd& x) const override {
    const VectorXd z = project_ ? project_->Project(x) : x;
    VectorXd d(means_.rows());
    for (int c = 0; c < means_.rows(); ++c) d[c] = (means_.row(c).transpose() - z).norm();
    return d;
  }

 private:
  MatrixXd means_;  // classes x dims
  std::optional<Pca> project_;
};

class SoftmaxScorer : public Scorer {
 public:
  SoftmaxScorer(Pca pca, SoftmaxModel model) : pca_(std::move(pca)), model_(std::move(model)) {}
  VectorXd Distances(const VectorXd& x) const override {
    return VectorXd::Ones(model_.w.rows()) - model_.Posterior(pca_.Project(x));
  }

 private:
  Pca pca_;
  SoftmaxModel model_;
};

MatrixXd ClassMeans(const MatrixXd& x, const std::vector<int>& labels, int classes) {
  MatrixXd m = MatrixXd::Zero(classes, x.cols());
  VectorXd n = VectorXd::Zero(classes);
  for (int i = 0; i < x.rows(); ++i) m.row(labels[i]) += x.row(i), n[labels[i]] += 1;
  for (int c = 0; c < classes; ++c) {
    if (n[c] > 0) m.row(c) /= n[c];
  }
  return m;
}

std::unique_ptr<Scorer> TrainScorer(IdentityPipeline pipeline, const MatrixXd& x,
                                    const std::vector<int>& labels, int classes);

// The fused distance (identity.h): each part's distance divided by its own scale, averaged.
class FusedScorer : public Scorer {
 public:
  FusedScorer(std::unique_ptr<Scorer> deep, std::unique_ptr<Scorer> classic, FusionScales scales)
      : deep_(std::move(deep)), classic_(std::move(classic)), scales_(scales) {}
  VectorXd Distances(const VectorXd& x) const override {
    const VectorXd d = deep_->Distances(x.head(kDeepDims));
    const VectorXd c = classic_->Distances(x.tail(x.size() - kDeepDims));
    return FuseDistances(d, c, scales_);
  }

 private:
  std::unique_ptr<Scorer> deep_, classic_;
  FusionScales scales_;
};

// Every class in [0, classes) must have at least one sample. A fused scorer gets scales 1 here
// (TrainFused sets the real ones).
std::unique_ptr<Scorer> TrainScorer(IdentityPipeline pipeline, const MatrixXd& x,
                                    const std::vector<int>& labels, int classes) {
  if (pipeline == IdentityPipeline::kFused) {
    return std::make_unique<FusedScorer>(
        TrainScorer(IdentityPipeline::kDeep, x.leftCols(kDeepDims), labels, classes),
        TrainScorer(IdentityPipeline::kClassic, x.rightCols(x.cols() - kDeepDims), labels, classes),
        FusionScales{});
  }
  if (pipeline == IdentityPipeline::kDeep) {
    return std::make_unique<MeanScorer>(ClassMeans(x, labels, classes), std::nullopt);
  }
  Pca pca = FitPca(x, kPcaVariance, static_cast<int>(x.rows()) - 1);
  MatrixXd z(x.rows(), pca.basis.cols());
  for (int i = 0; i < x.rows(); ++i) z.row(i) = pca.Project(x.row(i).transpose()).transpose();
  if (classes == 1) return std::make_unique<MeanScorer>(ClassMeans(z, labels, 1), std::move(pca));
  SoftmaxModel model = FitSoftmax(z, labels, classes, kSoftmaxL2);
  return std::make_unique<SoftmaxScorer>(std::move(pca), std::move(model));
}

struct Dataset {
  std::vector<std::string> names;  // class index -> person id (sorted)
  std::vector<int> labels;
  MatrixXd x;
};

Dataset MakeDataset(const std::vector<LabelledFeature>& enrolled) {
  Dataset d;
  std::map<std::string, int> index;
  for (const auto& f : enrolled) index.emplace(f.person_id, 0);
  for (auto& [name, i] : index) i = static_cast<int>(d.names.size()), d.names.push_back(name);
  d.x.resize(static_cast<Eigen::Index>(enrolled.size()),
             static_cast<Eigen::Index>(enrolled[0].feature.size()));
  for (size_t i = 0; i < enrolled.size(); ++i) {
    d.labels.push_back(index[enrolled[i].person_id]);
    for (size_t j = 0; j < enrolled[i].feature.size(); ++j) d.x(i, j) = enrolled[i].feature[j];
  }
  return d;
}

// Held-out distances of every sample to every class, from a scorer trained without the sample
// (deep: exact leave-one-out; classic: kClassicFolds folds by index within the class). Row i is
// NaN for classes absent from sample i's training part; all NaN when nothing could be held out.
MatrixXd HeldOutMatrix(IdentityPipeline pipeline, const MatrixXd& xs, const Dataset& d) {
  const int n = static_cast<int>(xs.rows());
  const int classes = static_cast<int>(d.names.size());
  MatrixXd out = MatrixXd::Constant(n, classes, std::numeric_limits<double>::quiet_NaN());
  std::vector<int> within(n), count(classes, 0);
  for (int i = 0; i < n; ++i) within[i] = count[d.labels[i]]++;
  const int max_count = *std::max_element(count.begin(), count.end());
  if (max_count < 2) return out;
  const bool loo = pipeline == IdentityPipeline::kDeep;
  const int folds = loo ? n : std::min(kClassicFolds, max_count);
  for (int f = 0; f < folds; ++f) {
    std::vector<int> train, test;
    for (int i = 0; i < n; ++i) ((loo ? i : within[i] % folds) == f ? test : train).push_back(i);
    if (train.empty() || test.empty()) continue;
    // Remap the classes present in the training part to 0..k-1.
    std::vector<int> remap(classes, -1), back;
    for (int i : train) {
      if (remap[d.labels[i]] < 0) {
        remap[d.labels[i]] = static_cast<int>(back.size());
        back.push_back(d.labels[i]);
      }
    }
    MatrixXd x(train.size(), xs.cols());
    std::vector<int> labels;
    for (size_t r = 0; r < train.size(); ++r) {
      x.row(r) = xs.row(train[r]);
      labels.push_back(remap[d.labels[train[r]]]);
    }
    const auto scorer = TrainScorer(pipeline, x, labels, static_cast<int>(back.size()));
    for (int i : test) {
      const VectorXd dist = scorer->Distances(xs.row(i).transpose());
      for (size_t c = 0; c < back.size(); ++c) out(i, back[c]) = dist[static_cast<Eigen::Index>(c)];
    }
  }
  return out;
}

HeldOutDistances FromMatrix(const MatrixXd& m, const Dataset& d) {
  HeldOutDistances out;
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    const double own = m(i, d.labels[i]);
    if (!std::isnan(own)) out.genuine.push_back(static_cast<float>(own));
    double other = std::numeric_limits<double>::infinity();
    for (Eigen::Index c = 0; c < m.cols(); ++c) {
      if (c != d.labels[i] && !std::isnan(m(i, c))) other = std::min(other, m(i, c));
    }
    if (std::isfinite(other)) out.impostor.push_back(static_cast<float>(other));
  }
  return out;
}

// Scales of the fused distance from the parts' held-out genuine distances (identity.h).
FusionScales ScalesFrom(const HeldOutDistances& deep, const HeldOutDistances& classic) {
  FusionScales s;
  s.deep = std::max(CalibrateThreshold(deep.genuine, kKeepGenuine, kDeepFallbackThreshold), 1e-3f);
  s.classic =
      std::max(CalibrateThreshold(classic.genuine, kKeepGenuine, kClassicFallbackThreshold), 1e-3f);
  return s;
}

struct HeldOutAll {
  HeldOutDistances distances;
  FusionScales scales;  // fused only
};

HeldOutAll HeldOut(IdentityPipeline pipeline, const Dataset& d) {
  HeldOutAll out;
  if (pipeline != IdentityPipeline::kFused) {
    out.distances = FromMatrix(HeldOutMatrix(pipeline, d.x, d), d);
    return out;
  }
  const MatrixXd deep = HeldOutMatrix(IdentityPipeline::kDeep, d.x.leftCols(kDeepDims), d);
  const MatrixXd classic =
      HeldOutMatrix(IdentityPipeline::kClassic, d.x.rightCols(d.x.cols() - kDeepDims), d);
  out.scales = ScalesFrom(FromMatrix(deep, d), FromMatrix(classic, d));
  MatrixXd fused(deep.rows(), deep.cols());
  for (Eigen::Index i = 0; i < deep.rows(); ++i) {
    fused.row(i) =
        FuseDistances(deep.row(i).transpose(), classic.row(i).transpose(), out.scales).transpose();
  }
  out.distances = FromMatrix(fused, d);
  return out;
}

class Classifier : public IdentityClassifier {
 public:
  Classifier(IdentityPipeline pipeline, std::vector<std::string> names, size_t dims,
             std::unique_ptr<Scorer> scorer, float threshold)
      : pipeline_(pipeline),
        names_(std::move(names)),
        dims_(dims),
        scorer_(std::move(scorer)),
        threshold_(threshold) {}
  IdentityPipeline pipeline() const override { return pipeline_; }
  float threshold() const override { return threshold_; }
  int num_people() const override { return static_cast<int>(names_.size()); }

  IdentityResult Classify(const std::vector<float>& feature) const override {
    IdentityResult r;
    r.threshold = threshold_;
    if (feature.size() != dims_) {  // a feature of another pipeline: never a match
      r.distance = std::numeric_limits<float>::infinity();
      r.confidence = 1.0f;
      return r;
    }
    VectorXd x(feature.size());
    for (size_t i = 0; i < feature.size(); ++i) x[i] = feature[i];
    const VectorXd d = scorer_->Distances(x);
    Eigen::Index best = 0;
    d.minCoeff(&best);
    r.distance = static_cast<float>(d[best]);
    r.known = r.distance <= threshold_;
    if (r.known) r.person_id = names_[best];
    r.confidence = Confidence(r.distance, r.known);
    return r;
  }

 private:
  // Confidence in the decision returned: 0.5 at the threshold, rising linearly away from it.
  float Confidence(float d, bool known) const {
    const bool posterior = pipeline_ == IdentityPipeline::kClassic && names_.size() > 1;
    const float t = std::max(threshold_, 1e-6f);
    float c;
    if (posterior) {  // d = 1 - top posterior
      c = known ? 1.0f - d : 0.5f + 0.5f * (d - t) / std::max(1.0f - t, 1e-6f);
    } else {
      c = known ? 1.0f - d / (2 * t) : 0.5f + 0.5f * (d - t) / t;
    }
    return std::clamp(c, 0.5f, 1.0f);
  }

  IdentityPipeline pipeline_;
  std::vector<std::string> names_;
  size_t dims_;
  std::unique_ptr<Scorer> scorer_;
  float threshold_;
};

absl::Status Validate(IdentityPipeline pipeline, const std::vector<LabelledFeature>& enrolled) {
  if (enrolled.empty()) {
    return absl::InvalidArgumentError("no enrolled features to train the identity classifier on");
  }
  const size_t dims = enrolled[0].feature.size();
  if (dims == 0) return absl::InvalidArgumentError("enrolled feature 0 is empty");
  if (pipeline == IdentityPipeline::kFused && dims <= static_cast<size_t>(kDeepDims)) {
    return absl::InvalidArgumentError(absl::StrCat("a fused feature has more than ", kDeepDims,
                                                   " values (descriptor + classic); got ", dims));
  }
  for (size_t i = 0; i < enrolled.size(); ++i) {
    if (enrolled[i].feature.size() != dims) {
      return absl::InvalidArgumentError(
          absl::StrCat("enrolled feature ", i, " (person '", enrolled[i].person_id, "') has ",
                       enrolled[i].feature.size(), " values; feature 0 has ", dims));
    }
    if (enrolled[i].person_id.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("enrolled feature ", i, " has no person id"));
    }
    for (float v : enrolled[i].feature) {
      if (!std::isfinite(v)) {
        return absl::InvalidArgumentError(
            absl::StrCat("enrolled feature ", i, " has a non-finite value"));
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

VectorXd Pca::Project(const VectorXd& x) const {
  return (basis.transpose() * (x - mean)).cwiseProduct(scale);
}

Pca FitPca(const MatrixXd& x, double variance, int max_components) {
  Pca p;
  const Eigen::Index n = x.rows();
  p.mean = x.colwise().mean().transpose();
  const MatrixXd xc = x.rowwise() - p.mean.transpose();
  const MatrixXd gram = xc * xc.transpose();
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(gram);
  const VectorXd& values = eig.eigenvalues();  // ascending
  const double total = values.cwiseMax(0.0).sum();
  int k = 0;
  double kept = 0;
  for (Eigen::Index i = n - 1; i >= 0 && k < max_components; --i) {
    if (values[i] <= 1e-12 * std::max(total, 1e-300) || kept >= variance * total) break;
    kept += values[i];
    ++k;
  }
  p.basis.resize(x.cols(), k);
  p.scale.resize(k);
  for (int j = 0; j < k; ++j) {
    const Eigen::Index i = n - 1 - j;
    p.basis.col(j) = xc.transpose() * eig.eigenvectors().col(i) / std::sqrt(values[i]);
    p.scale[j] = 1.0 / std::sqrt(values[i] / static_cast<double>(n));
  }
  return p;
}

VectorXd SoftmaxModel::Posterior(const VectorXd& z) const {
  const Eigen::Index k = w.cols() - 1;
  VectorXd a = w.leftCols(k) * z + w.col(k);
  a.array() -= a.maxCoeff();
  a = a.array().exp();
  return a / a.sum();
}

SoftmaxModel FitSoftmax(const MatrixXd& z, const std::vector<int>& labels, int classes, double l2,
                        int max_iterations) {
  const Eigen::Index n = z.rows(), k = z.cols(), p = classes * (k + 1);
  MatrixXd za(n, k + 1);
  za << z, VectorXd::Ones(n);
  // Loss and gradient over the flattened (column-major) weight matrix.
  const auto eval = [&](const VectorXd& theta, VectorXd* grad) {
    const Eigen::Map<const MatrixXd> w(theta.data(), classes, k + 1);
    MatrixXd a = za * w.transpose();  // n x classes
    double loss = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double m = a.row(i).maxCoeff();
      a.row(i) = (a.row(i).array() - m).exp();
      const double s = a.row(i).sum();
      loss -= std::log(a(i, labels[i]) / s);
      a.row(i) /= s;
      a(i, labels[i]) -= 1.0;
    }
    loss /= static_cast<double>(n);
    MatrixXd g = a.transpose() * za / static_cast<double>(n);
    g.leftCols(k) += l2 * w.leftCols(k);
    loss += 0.5 * l2 * w.leftCols(k).squaredNorm();
    *grad = Eigen::Map<VectorXd>(g.data(), p);
    return loss;
  };
  VectorXd theta = VectorXd::Zero(p), grad(p);
  double f = eval(theta, &grad);
  std::deque<std::pair<VectorXd, VectorXd>> memory;  // (s, y) pairs, newest last
  constexpr size_t kMemory = 10;
  for (int it = 0; it < max_iterations && grad.norm() > 1e-7; ++it) {
    // Two-loop recursion for the L-BFGS direction.
    VectorXd q = -grad;
    std::vector<double> alpha(memory.size());
    for (int j = static_cast<int>(memory.size()) - 1; j >= 0; --j) {
      const auto& [s, y] = memory[j];
      alpha[j] = s.dot(q) / y.dot(s);
      q -= alpha[j] * y;
    }
    if (!memory.empty())
      q *= memory.back().first.dot(memory.back().second) / memory.back().second.squaredNorm();
    for (size_t j = 0; j < memory.size(); ++j) {
      const auto& [s, y] = memory[j];
      q += s * (alpha[j] - y.dot(q) / y.dot(s));
    }
    if (q.dot(grad) >= 0) q = -grad, memory.clear();
    // Backtracking (Armijo) line search.
    double step = 1.0;
    VectorXd next, next_grad(p);
    double next_f = 0;
    for (int ls = 0; ls < 40; ++ls, step *= 0.5) {
      next = theta + step * q;
      next_f = eval(next, &next_grad);
      if (next_f <= f + 1e-4 * step * q.dot(grad)) break;
    }
    const VectorXd s = next - theta, y = next_grad - grad;
    const double change = f - next_f;
    theta = next, grad = next_grad, f = next_f;
    if (y.dot(s) > 1e-12) {
      memory.emplace_back(s, y);
      if (memory.size() > kMemory) memory.pop_front();
    }
    if (change >= 0 && change < 1e-12 * std::max(1.0, std::abs(f))) break;
  }
  SoftmaxModel m;
  m.w = Eigen::Map<MatrixXd>(theta.data(), classes, k + 1);
  return m;
}

float CalibrateThreshold(std::vector<float> genuine, double keep, float fallback) {
  if (genuine.empty()) return fallback;
  std::sort(genuine.begin(), genuine.end());
  const double pos = keep * static_cast<double>(genuine.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, genuine.size() - 1);
  const double frac = pos - static_cast<double>(lo);
  return static_cast<float>(genuine[lo] + frac * (genuine[hi] - genuine[lo]));
}

HeldOutDistances HeldOutIdentityDistances(IdentityPipeline pipeline,
                                          const std::vector<LabelledFeature>& enrolled) {
  if (!Validate(pipeline, enrolled).ok()) return {};
  return HeldOut(pipeline, MakeDataset(enrolled)).distances;
}

float CalibrateOpenSetThreshold(const HeldOutDistances& held_out, float fallback,
                                const OpenSetCalibration& calibration) {
  const float genuine = CalibrateThreshold(held_out.genuine, calibration.keep_genuine, fallback);
  if (held_out.genuine.empty() || held_out.impostor.empty()) return genuine;
  const float impostor = CalibrateThreshold(held_out.impostor, calibration.impostor_quantile, 0);
  if (impostor <= genuine) return genuine;
  return genuine + static_cast<float>(calibration.toward_impostors) * (impostor - genuine);
}

OpenSetCalibration DefaultCalibration(IdentityPipeline pipeline) {
  OpenSetCalibration c;
  switch (pipeline) {
    case IdentityPipeline::kClassic:
      c.toward_impostors = kClassicTowardImpostors;
      break;
    case IdentityPipeline::kDeep:
      c.toward_impostors = kDeepTowardImpostors;
      break;
    case IdentityPipeline::kFused:
      c.toward_impostors = kFusedTowardImpostors;
      break;
  }
  return c;
}

VectorXd FuseDistances(const VectorXd& deep, const VectorXd& classic, const FusionScales& s) {
  return (deep / s.deep + classic / s.classic) / 2.0;
}

absl::StatusOr<std::shared_ptr<const IdentityClassifier>> TrainIdentityClassifier(
    IdentityPipeline pipeline, const std::vector<LabelledFeature>& enrolled,
    const IdentityTrainOptions& options) {
  if (absl::Status s = Validate(pipeline, enrolled); !s.ok()) return s;
  const Dataset d = MakeDataset(enrolled);
  float threshold = options.threshold_override;
  const OpenSetCalibration calibration = options.calibration.value_or(DefaultCalibration(pipeline));
  const int classes = static_cast<int>(d.names.size());
  std::unique_ptr<Scorer> scorer;
  if (pipeline == IdentityPipeline::kFused) {
    // The scales need the parts' held-out distances whether or not the threshold is overridden.
    const HeldOutAll held = HeldOut(pipeline, d);
    if (std::isnan(threshold)) {
      threshold = CalibrateOpenSetThreshold(held.distances, kFusedFallbackThreshold, calibration);
    }
    scorer = std::make_unique<FusedScorer>(
        TrainScorer(IdentityPipeline::kDeep, d.x.leftCols(kDeepDims), d.labels, classes),
        TrainScorer(IdentityPipeline::kClassic, d.x.rightCols(d.x.cols() - kDeepDims), d.labels,
                    classes),
        held.scales);
  } else {
    if (std::isnan(threshold)) {
      const float fallback =
          pipeline == IdentityPipeline::kDeep ? kDeepFallbackThreshold : kClassicFallbackThreshold;
      threshold = CalibrateOpenSetThreshold(HeldOut(pipeline, d).distances, fallback, calibration);
    }
    scorer = TrainScorer(pipeline, d.x, d.labels, classes);
  }
  return std::shared_ptr<const IdentityClassifier>(std::make_shared<Classifier>(
      pipeline, d.names, static_cast<size_t>(d.x.cols()), std::move(scorer), threshold));
}

}  // namespace rubi::faces
