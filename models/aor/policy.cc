// Built-in and learned wrist-action policies.
#include "models/aor/policy.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "models/aor/nn.h"

namespace rubi::aor {
namespace {

// A move shorter than this is "no move" (an offset clamped at the range end).
constexpr double kNoMove = 1e-9;

template <typename Vec>
int ArgmaxAllowed(const Vec& scores, std::span<const bool> allowed) {
  int best = -1;
  for (int a = 0; a < static_cast<int>(allowed.size()); ++a) {
    if (!allowed[a]) continue;
    if (best < 0 || scores[a] > scores[best]) best = a;
  }
  return std::max(best, 0);
}

class RandomPolicy : public Policy {
 public:
  explicit RandomPolicy(uint64_t seed) : rng_(seed) {}
  int SelectAction(const PolicyContext& ctx) override {
    const auto n = std::count(ctx.allowed.begin(), ctx.allowed.end(), true);
    if (n == 0) return 0;
    uint64_t k = rng_.Below(static_cast<uint64_t>(n));
    for (size_t a = 0; a < ctx.allowed.size(); ++a) {
      if (ctx.allowed[a] && k-- == 0) return static_cast<int>(a);
    }
    return 0;
  }
  bool ActsOnPrior() const override { return true; }
  size_t MemoryBytes() const override { return sizeof(*this); }

 private:
  SplitMix64 rng_;
};

// Relative actions: keep turning in the current direction by the smallest
// allowed offset that actually moves the wrist; when none does (end of the
// range, or everything that way visited) reverse. Absolute: the next allowed
// position in list order after the last one chosen.
class SequentialPolicy : public Policy {
 public:
  int SelectAction(const PolicyContext& ctx) override {
    const ActionSet& actions = ctx.model->actions;
    const AngleRange& range = ctx.model->arm_range[static_cast<int>(ctx.arm)];
    const int A = static_cast<int>(actions.size());
    // An offset within the model's angle tolerance reaches the same pose (the
    // same frame of a recorded track): with revisits allowed, counting it as
    // a move would keep the wrist where it is for ever.
    const double no_move = std::max(kNoMove, ctx.model->angle_tolerance);
    auto moves = [&](int a) {
      return std::abs(actions.TargetAngle(a, ctx.current_angle, range) - ctx.current_angle) >
             no_move;
    };
    if (actions.kind == ActionKind::kAbsolute) {
      for (int k = 0; k < A; ++k) {
        const int a = (cursor_ + k) % A;
        if (ctx.allowed[a] && moves(a)) {
          cursor_ = (a + 1) % A;
          return a;
        }
      }
      return FirstAllowed(ctx.allowed);
    }
    for (int turn = 0; turn < 2; ++turn) {
      int best = -1;
      for (int a = 0; a < A; ++a) {
        if (!ctx.allowed[a] || actions.values[a] * direction_ <= 0 || !moves(a)) continue;
        if (best < 0 || std::abs(actions.values[a]) < std::abs(actions.values[best])) best = a;
      }
      if (best >= 0) return best;
      direction_ = -direction_;
    }
    // Nothing moves: the smallest allowed offset.
    int best = -1;
    for (int a = 0; a < A; ++a) {
      if (ctx.allowed[a] &&
          (best < 0 || std::abs(actions.values[a]) < std::abs(actions.values[best])))
        best = a;
    }
    return std::max(best, 0);
  }
  bool ActsOnPrior() const override { return true; }
  size_t MemoryBytes() const override { return sizeof(*this); }

 private:
  static int FirstAllowed(std::span<const bool> allowed) {
    for (size_t a = 0; a < allowed.size(); ++a) {
      if (allowed[a]) return static_cast<int>(a);
    }
    return 0;
  }
  int direction_ = 1;
  int cursor_ = 0;
};

class InfoGainPolicy : public Policy {
 public:
  int SelectAction(const PolicyContext& ctx) override {
    const std::vector<double> ig =
        InformationGains(*ctx.model, ctx.arm, ctx.current_angle, ctx.posterior);
    return ArgmaxAllowed(ig, ctx.allowed);
  }
  bool ActsOnPrior() const override { return true; }
  size_t MemoryBytes() const override { return sizeof(*this); }
};

std::span<const float> Features(const PolicyContext& ctx, PolicyInput input,
                                std::vector<float>* scratch) {
  if (input != PolicyInput::kPosteriorContext && input != PolicyInput::kRankedContext)
    return ctx.belief->PolicyFeatures(input);
  PosteriorContextFeatures(ctx, input == PolicyInput::kRankedContext, scratch);
  return *scratch;
}

class QNetworkPolicy : public Policy {
 public:
  explicit QNetworkPolicy(std::shared_ptr<const QNetworkWeights> net) : net_(std::move(net)) {}
  int SelectAction(const PolicyContext& ctx) override {
    const Eigen::VectorXf q = QNetworkForward(*net_, Features(ctx, net_->input, &features_));
    return ArgmaxAllowed(q, ctx.allowed);
  }
  bool ActsOnPrior() const override { return false; }
  size_t MemoryBytes() const override {
    return sizeof(*this) + features_.capacity() * sizeof(float);
  }

 private:
  std::shared_ptr<const QNetworkWeights> net_;
  std::vector<float> features_;
};

class LstmPolicy : public Policy {
 public:
  explicit LstmPolicy(std::shared_ptr<const LstmWeights> net)
      : net_(std::move(net)), state_(LstmInitialState(*net_)) {}
  int SelectAction(const PolicyContext& ctx) override {
    const Eigen::VectorXf p = LstmStep(*net_, Features(ctx, net_->input, &features_), &state_);
    return ArgmaxAllowed(p, ctx.allowed);
  }
  bool ActsOnPrior() const override { return false; }
  size_t MemoryBytes() const override {
    size_t bytes = sizeof(*this) +
                   (state_.h.capacity() + state_.c.capacity()) * sizeof(Eigen::VectorXf) +
                   features_.capacity() * sizeof(float);
    for (const auto& v : state_.h) bytes += v.size() * sizeof(float);
    for (const auto& v : state_.c) bytes += v.size() * sizeof(float);
    return bytes;
  }

 private:
  std::shared_ptr<const LstmWeights> net_;
  LstmState state_;
  std::vector<float> features_;
};

}  // namespace

uint64_t SplitMix64::Next() {
  uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

uint64_t SplitMix64::Below(uint64_t n) {
  if (n <= 1) return 0;
  // Rejection removes the modulo bias: accept only below a multiple of n.
  const uint64_t limit = (~uint64_t{0}) - (~uint64_t{0}) % n;
  uint64_t x;
  do {
    x = Next();
  } while (x >= limit);
  return x % n;
}

void PosteriorContextFeatures(const PolicyContext& ctx, bool ranked, std::vector<float>* out) {
  constexpr double kLogFloor = 1e-4;
  const double scale = -std::log(kLogFloor);
  out->clear();
  for (double p : ctx.posterior) {
    out->push_back(static_cast<float>(1.0 + std::log(std::max(p, kLogFloor)) / scale));
  }
  if (ranked) std::sort(out->begin(), out->end(), std::greater<float>());
  const AngleRange& range = ctx.model->arm_range[static_cast<int>(ctx.arm)];
  const double width = range.max_angle - range.min_angle;
  out->push_back(static_cast<float>(
      width > 0 ? (range.Clamp(ctx.current_angle) - range.min_angle) / width : 0.0));
  for (bool a : ctx.allowed) out->push_back(a ? 1.0f : 0.0f);
}

double Entropy(std::span<const double> p) {
  double h = 0.0;
  for (double v : p) {
    if (v > 0) h -= v * std::log(v);
  }
  return h;
}

std::vector<double> InformationGains(const ObjectModel& model, Arm arm, double current_angle,
                                     std::span<const double> posterior) {
  const auto& obs = model.observation[static_cast<int>(arm)];
  if (!obs.has_value()) return {};
  const AngleRange& range = model.arm_range[static_cast<int>(arm)];
  const int C = model.num_labels();
  const double h_prior = Entropy(posterior);
  std::vector<double> gains(model.actions.size(), 0.0);
  std::vector<double> p_obs(C);
  for (size_t a = 0; a < model.actions.size(); ++a) {
    const int bin = obs->BinOf(model.actions.TargetAngle(a, current_angle, range), range);
    std::fill(p_obs.begin(), p_obs.end(), 0.0);
    for (int c = 0; c < C; ++c) {
      const float* row = obs->Row(bin, c);
      for (int p = 0; p < C; ++p) p_obs[p] += posterior[c] * row[p];
    }
    // sum_p P(p) H(b'_p) = -sum_p sum_c b(c) P(p|c) log(b(c) P(p|c) / P(p)).
    double expected_h = 0.0;
    for (int c = 0; c < C; ++c) {
      if (posterior[c] <= 0) continue;
      const float* row = obs->Row(bin, c);
      for (int p = 0; p < C; ++p) {
        const double joint = posterior[c] * row[p];
        if (joint > 0) expected_h -= joint * std::log(joint / p_obs[p]);
      }
    }
    gains[a] = h_prior - expected_h;
  }
  return gains;
}

absl::StatusOr<std::unique_ptr<Policy>> MakePolicy(const ObjectModel& model, Arm arm,
                                                   std::string_view name, uint64_t seed) {
  if (name == "random") return std::make_unique<RandomPolicy>(seed);
  if (name == "sequential") return std::make_unique<SequentialPolicy>();
  const std::vector<std::string> names = model.PolicyNames();
  const bool offered = std::find(names.begin(), names.end(), name) != names.end();
  if (name == "infogain" && offered) {
    if (!model.observation[static_cast<int>(arm)].has_value()) {
      return absl::FailedPreconditionError(
          absl::StrCat("policy 'infogain' needs an observation model for the ", ArmName(arm),
                       " arm; model '", model.name, "' has none for it"));
    }
    return std::make_unique<InfoGainPolicy>();
  }
  auto it = model.learned_policies.find(std::string(name));
  if (!offered || it == model.learned_policies.end()) {
    return absl::InvalidArgumentError(absl::StrCat("unknown policy '", std::string(name),
                                                   "' for model '", model.name,
                                                   "'; valid: ", absl::StrJoin(names, ", ")));
  }
  if (it->second.kind == LearnedPolicy::Kind::kQNetwork) {
    return std::make_unique<QNetworkPolicy>(it->second.qnet);
  }
  return std::make_unique<LstmPolicy>(it->second.lstm);
}

}  // namespace rubi::aor
