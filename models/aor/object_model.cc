// ObjectModel's in-memory behaviour and validation. Loading and saving live in
// object_model_io.cc.
#include "models/aor/object_model.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace rubi::aor {
namespace {

constexpr double kRowSumTolerance = 1e-3;

bool AllFinite(const float* p, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(p[i])) return false;
  }
  return true;
}

absl::Status CheckDense(const DenseLayer& layer, const std::string& where, int64_t in) {
  if (layer.weight.cols() != in) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": weight has ", layer.weight.cols(), " inputs, expected ", in));
  }
  if (layer.bias.size() != layer.weight.rows()) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": bias has ", layer.bias.size(),
                                                   " entries, weight has ", layer.weight.rows(),
                                                   " outputs"));
  }
  if (!AllFinite(layer.weight.data(), layer.weight.size()) ||
      !AllFinite(layer.bias.data(), layer.bias.size())) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": weights contain NaN or Inf"));
  }
  return absl::OkStatus();
}

}  // namespace

const char* ArmName(Arm arm) { return arm == Arm::kLeft ? "left" : "right"; }

double AngleRange::Clamp(double angle) const { return std::clamp(angle, min_angle, max_angle); }

bool AngleRange::Contains(double angle, double tolerance) const {
  return angle >= min_angle - tolerance && angle <= max_angle + tolerance;
}

double ActionSet::TargetAngle(size_t action, double current, const AngleRange& range) const {
  const double v = values[action];
  return range.Clamp(kind == ActionKind::kRelative ? current + v : v);
}

size_t ActionSet::NearestAction(double from, double to, const AngleRange& range) const {
  size_t best = 0;
  double best_dist = INFINITY;
  for (size_t a = 0; a < values.size(); ++a) {
    const double dist = std::abs(TargetAngle(a, from, range) - to);
    // Ties (e.g. several offsets clamped to the same end) go to the smaller
    // move, the one the robot most plausibly made.
    const bool tie = std::abs(dist - best_dist) <= 1e-12;
    if ((!tie && dist < best_dist) || (tie && std::abs(values[a]) < std::abs(values[best]))) {
      best = a;
      best_dist = std::min(dist, best_dist);
    }
  }
  return best;
}

int ObservationModel::BinOf(double angle, const AngleRange& range) const {
  if (num_bins <= 1) return 0;
  const double t = (angle - range.min_angle) / (range.max_angle - range.min_angle);
  const double bin = std::floor(t * num_bins);
  if (!(bin >= 0)) return 0;  // also NaN
  return static_cast<int>(std::min<double>(bin, num_bins - 1));
}

void DirichletParams::ComputeNormalisers() {
  log_norm.assign(static_cast<size_t>(num_slots) * num_labels, 0.0);
  for (int s = 0; s < num_slots; ++s) {
    for (int o = 0; o < num_labels; ++o) {
      const double* a = Alpha(s, o);
      double sum = 0.0, sum_lg = 0.0;
      for (int c = 0; c < num_labels; ++c) {
        sum += a[c];
        sum_lg += std::lgamma(a[c]);
      }
      log_norm[static_cast<size_t>(s) * num_labels + o] = std::lgamma(sum) - sum_lg;
    }
  }
}

std::vector<std::string> ObjectModel::PolicyNames() const {
  std::vector<std::string> names = {"random", "sequential"};
  if (observation[0].has_value() || observation[1].has_value()) names.push_back("infogain");
  for (const auto& [name, unused] : learned_policies) names.push_back(name);
  return names;
}

absl::Status ObjectModel::Validate() const {
  const std::string m = absl::StrCat("model '", name, "'");
  const int C = num_labels();
  const int A = static_cast<int>(actions.size());
  if (C < 1) return absl::InvalidArgumentError(absl::StrCat(m, ": labels is empty"));
  std::set<std::string> seen;
  for (int i = 0; i < C; ++i) {
    if (labels[i].empty()) {
      return absl::InvalidArgumentError(absl::StrCat(m, ": labels[", i, "] is empty"));
    }
    if (!seen.insert(labels[i]).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(m, ": labels[", i, "] '", labels[i], "' appears more than once"));
    }
  }
  if (A < 1) return absl::InvalidArgumentError(absl::StrCat(m, ": actions.values is empty"));
  for (int a = 0; a < A; ++a) {
    if (!std::isfinite(actions.values[a])) {
      return absl::InvalidArgumentError(
          absl::StrCat(m, ": actions.values[", a, "] = ", actions.values[a], " is not finite"));
    }
    if (actions.kind == ActionKind::kRelative && actions.values[a] == 0.0) {
      return absl::InvalidArgumentError(
          absl::StrCat(m, ": actions.values[", a, "] is a relative offset of 0 (no move)"));
    }
  }
  for (int arm = 0; arm < kNumArms; ++arm) {
    const AngleRange& r = arm_range[arm];
    const char* an = ArmName(static_cast<Arm>(arm));
    if (!std::isfinite(r.min_angle) || !std::isfinite(r.max_angle) ||
        !(r.min_angle < r.max_angle)) {
      return absl::InvalidArgumentError(
          absl::StrCat(m, ": arms.", an, " range [", r.min_angle, ", ", r.max_angle,
                       "] must be finite with min_angle < max_angle"));
    }
    if (!observation[arm].has_value()) continue;
    const ObservationModel& ob = *observation[arm];
    const std::string where = absl::StrCat(m, ": arms.", an, ".observation_model");
    if (ob.num_bins < 1 || ob.num_labels != C ||
        ob.probs.size() != static_cast<size_t>(ob.num_bins) * C * C) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, ": shape is [", ob.num_bins, ", ", ob.num_labels, ", ", ob.num_labels, "] with ",
          ob.probs.size(), " values; expected [bins >= 1, ", C, ", ", C, "]"));
    }
    for (int b = 0; b < ob.num_bins; ++b) {
      for (int c = 0; c < C; ++c) {
        const float* row = ob.Row(b, c);
        double sum = 0.0;
        for (int p = 0; p < C; ++p) {
          if (!std::isfinite(row[p]) || row[p] < 0) {
            return absl::InvalidArgumentError(absl::StrCat(
                where, "[", b, "][", c, "][", p, "] = ", row[p], " must be a finite probability"));
          }
          sum += row[p];
        }
        if (std::abs(sum - 1.0) > kRowSumTolerance) {
          return absl::InvalidArgumentError(
              absl::StrCat(where, "[", b, "][", c, "] sums to ", sum, "; each row must sum to 1"));
        }
      }
    }
  }
  if (!std::isfinite(angle_tolerance) || angle_tolerance < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(m, ": angle_tolerance = ", angle_tolerance, " must be finite and >= 0"));
  }
  if (dirichlet.has_value()) {
    const DirichletParams& d = *dirichlet;
    const size_t n = static_cast<size_t>(d.num_slots) * d.num_labels * d.num_labels;
    if (d.num_slots != A + 1 || d.num_labels != C || d.alpha.size() != n) {
      return absl::InvalidArgumentError(
          absl::StrCat(m, ": dirichlet.alpha shape is [", d.num_slots, ", ", d.num_labels, ", ",
                       d.num_labels, "] with ", d.alpha.size(),
                       " values; expected [actions + 1 = ", A + 1, ", ", C, ", ", C, "]"));
    }
    for (size_t i = 0; i < n; ++i) {
      if (!std::isfinite(d.alpha[i]) || !(d.alpha[i] > 0)) {
        return absl::InvalidArgumentError(absl::StrCat(m, ": dirichlet.alpha entry ", i, " = ",
                                                       d.alpha[i], " must be finite and > 0"));
      }
    }
    if (d.log_norm.size() != static_cast<size_t>(d.num_slots) * C) {
      return absl::InvalidArgumentError(
          absl::StrCat(m, ": dirichlet.log_norm has ", d.log_norm.size(), " entries, expected ",
                       d.num_slots * C, " (call DirichletParams::ComputeNormalisers)"));
    }
  }
  const std::set<std::string> builtin = {"random", "sequential", "infogain"};
  for (const auto& [pname, policy] : learned_policies) {
    const std::string where = absl::StrCat(m, ": policies.", pname);
    if (pname.empty() || builtin.count(pname) ||
        pname.find_first_not_of(
            "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.") !=
            std::string::npos) {
      return absl::InvalidArgumentError(absl::StrCat(
          m, ": learned policy name '", pname,
          "' must be non-empty, use only letters, digits, '_', '-', '.', and not be a built-in"));
    }
    const PolicyInput input = policy.kind == LearnedPolicy::Kind::kQNetwork
                                  ? (policy.qnet ? policy.qnet->input : PolicyInput::kPosterior)
                                  : (policy.lstm ? policy.lstm->input : PolicyInput::kPosterior);
    if (input == PolicyInput::kDirichletState && !dirichlet.has_value()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": input dirichlet_state needs the model's dirichlet parameters"));
    }
    const int64_t in =
        input == PolicyInput::kPosterior ? C
        : input == PolicyInput::kPosteriorContext || input == PolicyInput::kRankedContext
            ? int64_t{C} + 1 + A
            : int64_t{C} * (A + 1) + C;
    if (policy.kind == LearnedPolicy::Kind::kQNetwork) {
      if (!policy.qnet || policy.qnet->layers.empty()) {
        return absl::InvalidArgumentError(absl::StrCat(where, ": Q-network has no layers"));
      }
      int64_t width = in;
      for (size_t i = 0; i < policy.qnet->layers.size(); ++i) {
        const DenseLayer& layer = policy.qnet->layers[i];
        absl::Status s = CheckDense(layer, absl::StrCat(where, ".layers[", i, "]"), width);
        if (!s.ok()) return s;
        width = layer.weight.rows();
      }
      if (width != A) {
        return absl::InvalidArgumentError(absl::StrCat(where, ": Q-network outputs ", width,
                                                       " values; the model has ", A, " actions"));
      }
    } else {
      const LstmWeights* l = policy.lstm.get();
      if (l == nullptr || l->layers.empty() || l->hidden < 1) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": LSTM needs hidden >= 1 and at least one layer"));
      }
      const int64_t H = l->hidden;
      for (size_t i = 0; i < l->layers.size(); ++i) {
        const auto& layer = l->layers[i];
        const std::string lw = absl::StrCat(where, ".layers[", i, "]");
        const int64_t want_in = i == 0 ? in : H;
        if (layer.w_ih.rows() != 4 * H || layer.w_ih.cols() != want_in) {
          return absl::InvalidArgumentError(
              absl::StrCat(lw, ".w_ih is [", layer.w_ih.rows(), ", ", layer.w_ih.cols(),
                           "], expected [4 * hidden = ", 4 * H, ", ", want_in, "]"));
        }
        if (layer.w_hh.rows() != 4 * H || layer.w_hh.cols() != H) {
          return absl::InvalidArgumentError(absl::StrCat(lw, ".w_hh is [", layer.w_hh.rows(), ", ",
                                                         layer.w_hh.cols(), "], expected [", 4 * H,
                                                         ", ", H, "]"));
        }
        if (layer.bias.size() != 4 * H) {
          return absl::InvalidArgumentError(
              absl::StrCat(lw, ".bias has ", layer.bias.size(), " entries, expected ", 4 * H));
        }
        if (!AllFinite(layer.w_ih.data(), layer.w_ih.size()) ||
            !AllFinite(layer.w_hh.data(), layer.w_hh.size()) ||
            !AllFinite(layer.bias.data(), layer.bias.size())) {
          return absl::InvalidArgumentError(absl::StrCat(lw, ": weights contain NaN or Inf"));
        }
      }
      absl::Status s = CheckDense(l->readout, absl::StrCat(where, ".readout"), H);
      if (!s.ok()) return s;
      if (l->readout.weight.rows() != A) {
        return absl::InvalidArgumentError(absl::StrCat(where, ".readout outputs ",
                                                       l->readout.weight.rows(),
                                                       " values; the model has ", A, " actions"));
      }
    }
  }
  const std::vector<std::string> names = PolicyNames();
  if (std::find(names.begin(), names.end(), default_policy) == names.end()) {
    return absl::InvalidArgumentError(absl::StrCat(
        m, ": default_policy '", default_policy, "' is not one of: ", absl::StrJoin(names, ", ")));
  }
  return absl::OkStatus();
}

}  // namespace rubi::aor
