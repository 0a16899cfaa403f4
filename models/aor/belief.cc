// Belief updates. Both keep their state in log space and renormalise with
// log-sum-exp, so long episodes and peaked views neither underflow nor
// overflow.
#include "models/aor/belief.h"

#include <algorithm>
#include <cmath>

#include "Eigen/Core"
#include "absl/strings/str_cat.h"
#include "models/common/special_functions.h"

namespace rubi::aor {
namespace {

// out[i] = exp(log_w[i] - logsumexp(log_w)), one exp per entry.
template <typename Out>
void SoftmaxInto(std::span<const double> log_w, Out* out) {
  Eigen::Map<const Eigen::ArrayXd> w(log_w.data(), static_cast<Eigen::Index>(log_w.size()));
  const Eigen::ArrayXd e = (w - w.maxCoeff()).exp();
  Eigen::Map<Eigen::Array<Out, Eigen::Dynamic, 1>>(out, w.size()) = (e / e.sum()).cast<Out>();
}

// log of the floored, renormalised belief.
void FlooredLog(std::span<const float> belief, double floor, std::vector<double>* out) {
  out->resize(belief.size());
  double sum = 0.0;
  for (float b : belief) sum += std::max<double>(b, floor);
  const double log_sum = std::log(sum);
  for (size_t i = 0; i < belief.size(); ++i) {
    (*out)[i] = std::log(std::max<double>(belief[i], floor)) - log_sum;
  }
}

class NaiveBayesBelief : public BeliefState {
 public:
  NaiveBayesBelief(int num_labels, double floor)
      : floor_(floor), log_post_(num_labels, 0.0), posterior_(num_labels, 1.0 / num_labels) {}

  // Runs once per Observe on the request path: logs and exps in float with
  // Eigen's packet math (~1 us at 136 labels; double-precision packet log/exp
  // were 2-7x slower here), accumulation in double.
  void Update(std::span<const float> view, int /*slot*/) override {
    const auto n = static_cast<Eigen::Index>(log_post_.size());
    // Pure-float statements, so Eigen uses its packet log/exp (a chained
    // mixed-type expression falls back to scalar logf/expf).
    thread_local std::vector<float> scratch;
    scratch.resize(log_post_.size());
    Eigen::Map<Eigen::ArrayXf> t(scratch.data(), n);
    t = Eigen::Map<const Eigen::ArrayXf>(view.data(), n).max(static_cast<float>(floor_));
    t = t.log();
    Eigen::Map<Eigen::ArrayXd> lp(log_post_.data(), n);
    lp += t.cast<double>();
    // Top label at 0, the rest no lower than kNaiveBayesLogRatioFloor.
    lp = (lp - lp.maxCoeff()).max(kNaiveBayesLogRatioFloor);
    t = lp.cast<float>();
    t = t.exp();
    Eigen::Map<Eigen::ArrayXd> post(posterior_.data(), n);
    post = t.cast<double>();
    post /= post.sum();
  }
  std::span<const double> Posterior() const override { return posterior_; }
  // Built on demand: only learned policies read features.
  std::span<const float> PolicyFeatures(PolicyInput) override {
    features_.resize(posterior_.size());
    for (size_t c = 0; c < posterior_.size(); ++c) features_[c] = static_cast<float>(posterior_[c]);
    return features_;
  }
  size_t MemoryBytes() const override {
    return sizeof(*this) + log_post_.capacity() * sizeof(double) +
           posterior_.capacity() * sizeof(double) + features_.capacity() * sizeof(float);
  }

 private:
  double floor_;
  std::vector<double> log_post_;
  std::vector<double> posterior_;
  std::vector<float> features_;
};

class DirichletBelief : public BeliefState {
 public:
  DirichletBelief(const DirichletParams& params, double floor)
      : params_(params),
        floor_(floor),
        log_l_(static_cast<size_t>(params.num_labels) * params.num_slots, 0.0),
        posterior_(params.num_labels, 1.0 / params.num_labels),
        latest_(params.num_labels, 1.0f / params.num_labels) {}

  void Update(std::span<const float> view, int slot) override {
    const int C = params_.num_labels;
    const int S = params_.num_slots;
    std::vector<double> log_b;
    FlooredLog(view, floor_, &log_b);
    std::vector<double> total(C, 0.0);
    for (int o = 0; o < C; ++o) {
      const double* alpha = params_.Alpha(slot, o);
      double ld = params_.log_norm[static_cast<size_t>(slot) * C + o];
      for (int c = 0; c < C; ++c) ld += (alpha[c] - 1.0) * log_b[c];
      log_l_[static_cast<size_t>(o) * S + slot] += ld;
      for (int s = 0; s < S; ++s) total[o] += log_l_[static_cast<size_t>(o) * S + s];
    }
    SoftmaxInto<double>(total, posterior_.data());
    std::copy(view.begin(), view.end(), latest_.begin());
  }
  std::span<const double> Posterior() const override { return posterior_; }
  std::span<const float> PolicyFeatures(PolicyInput input) override {
    // Allocated on demand: only learned policies read features, and most
    // episodes at scale run without one.
    if (input == PolicyInput::kPosterior) {
      features_.resize(posterior_.size());
      for (size_t c = 0; c < posterior_.size(); ++c)
        features_[c] = static_cast<float>(posterior_[c]);
      return features_;
    }
    features_.resize(log_l_.size() + latest_.size());
    SoftmaxInto<float>(log_l_, features_.data());
    std::copy(latest_.begin(), latest_.end(), features_.begin() + log_l_.size());
    return features_;
  }
  size_t MemoryBytes() const override {
    return sizeof(*this) + log_l_.capacity() * sizeof(double) +
           posterior_.capacity() * sizeof(double) + latest_.capacity() * sizeof(float) +
           features_.capacity() * sizeof(float);
  }

 private:
  const DirichletParams& params_;
  double floor_;
  std::vector<double> log_l_;  // [object][slot]
  std::vector<double> posterior_;
  std::vector<float> latest_;
  std::vector<float> features_;
};

}  // namespace

const char* BeliefUpdateName(BeliefUpdateKind kind) {
  return kind == BeliefUpdateKind::kNaiveBayes ? "naive_bayes" : "dirichlet";
}

absl::Status ValidateViewBelief(std::span<const float> raw, int num_labels,
                                std::vector<float>* out) {
  if (static_cast<int64_t>(raw.size()) != num_labels) {
    return absl::InvalidArgumentError(
        absl::StrCat("belief has ", raw.size(), " entries but model has ", num_labels, " labels"));
  }
  // Fast path: one pass that only sums; the slow path below runs only to name
  // the first bad entry.
  double sum = 0.0;
  bool all_ok = true;
  for (const float v : raw) {
    all_ok &= std::isfinite(v) && v >= 0.0f;
    sum += v;
  }
  if (!all_ok) {
    for (size_t i = 0; i < raw.size(); ++i) {
      const float v = raw[i];
      if (std::isnan(v)) return absl::InvalidArgumentError(absl::StrCat("belief[", i, "] is NaN"));
      if (std::isinf(v)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "belief[", i, "] is ", v > 0 ? "+Inf" : "-Inf", "; probabilities must be finite"));
      }
      if (v < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat("belief[", i, "] = ", v, " is negative; probabilities must be >= 0"));
      }
    }
  }
  if (!(sum > 0)) {
    return absl::InvalidArgumentError("belief sums to 0; at least one entry must be positive");
  }
  out->resize(raw.size());
  const float inv = static_cast<float>(1.0 / sum);
  for (size_t i = 0; i < raw.size(); ++i) (*out)[i] = raw[i] * inv;
  return absl::OkStatus();
}

std::unique_ptr<BeliefState> MakeNaiveBayesBelief(int num_labels, double floor) {
  return std::make_unique<NaiveBayesBelief>(num_labels, floor);
}

std::unique_ptr<BeliefState> MakeDirichletBelief(const DirichletParams& params, double floor) {
  return std::make_unique<DirichletBelief>(params, floor);
}

double DirichletLogDensity(std::span<const double> alpha, double log_norm,
                           std::span<const float> belief, double floor) {
  std::vector<double> log_b;
  FlooredLog(belief, floor, &log_b);
  double ld = log_norm;
  for (size_t c = 0; c < alpha.size(); ++c) ld += (alpha[c] - 1.0) * log_b[c];
  return ld;
}

std::vector<double> FitDirichlet(const std::vector<std::vector<float>>& beliefs,
                                 std::vector<double> init, int iterations, double floor) {
  const size_t C = init.size();
  if (beliefs.empty() || C == 0) return init;
  // The mean log belief is a sufficient statistic: the average
  // log-likelihood is lgamma(sum a) - sum lgamma(a_k) + sum (a_k - 1) m_k.
  std::vector<double> mean_log(C, 0.0), log_b;
  for (const auto& b : beliefs) {
    FlooredLog(b, floor, &log_b);
    for (size_t k = 0; k < C; ++k) mean_log[k] += log_b[k];
  }
  for (double& v : mean_log) v /= static_cast<double>(beliefs.size());
  auto objective = [&](const std::vector<double>& a) {
    double sum = 0.0, f = 0.0;
    for (size_t k = 0; k < C; ++k) {
      sum += a[k];
      f += (a[k] - 1.0) * mean_log[k] - std::lgamma(a[k]);
    }
    return f + std::lgamma(sum);
  };
  std::vector<double> alpha = std::move(init);
  std::vector<double> grad(C), trial(C);
  double f = objective(alpha);
  double step = 0.1;
  for (int it = 0; it < iterations; ++it) {
    double sum = 0.0;
    for (double a : alpha) sum += a;
    const double psi_sum = Digamma(sum);
    // Eq. 5.11 per sample, averaged; the chain rule through alpha = exp(u)
    // multiplies by alpha.
    for (size_t k = 0; k < C; ++k) {
      grad[k] = alpha[k] * (psi_sum - Digamma(alpha[k]) + mean_log[k]);
    }
    // Backtracking keeps plain gradient ascent stable across the very
    // different curvatures of small and large alpha.
    bool improved = false;
    for (int tries = 0; tries < 30 && !improved; ++tries) {
      for (size_t k = 0; k < C; ++k) {
        trial[k] = alpha[k] * std::exp(std::clamp(step * grad[k], -5.0, 5.0));
      }
      const double ft = objective(trial);
      if (std::isfinite(ft) && ft >= f) {
        improved = true;
        alpha.swap(trial);
        f = ft;
        step *= 1.5;
      } else {
        step *= 0.5;
      }
    }
    if (!improved) break;
  }
  return alpha;
}

}  // namespace rubi::aor
