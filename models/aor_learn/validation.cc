// Validation split of the training tracks for policy choices.
#include "models/aor_learn/validation.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <random>
#include <utility>

#include "models/aor_learn/eval.h"

namespace rubi::aor::learn {

std::vector<bool> ValidationSplit(const std::vector<BeliefTrack>& train, int num_labels,
                                  ValidationKind kind, uint64_t seed) {
  if (kind == ValidationKind::kObjects) {
    std::vector<int> idx(num_labels);
    for (int i = 0; i < num_labels; ++i) idx[i] = i;
    std::mt19937_64 rng(seed + 909);
    std::shuffle(idx.begin(), idx.end(), rng);
    std::vector<bool> held(num_labels, false);
    for (int i = 0; i < num_labels * 2 / 5; ++i) held[idx[i]] = true;
    std::vector<bool> val(train.size());
    for (size_t t = 0; t < train.size(); ++t) val[t] = held[train[t].label];
    return val;
  }
  // kGrasps and kAngleBlock hold out the same tracks.
  std::map<std::pair<int, int>, size_t> last;
  for (size_t t = 0; t < train.size(); ++t) {
    last[{train[t].label, static_cast<int>(train[t].arm)}] = t;
  }
  std::vector<bool> val(train.size(), false);
  for (const auto& [key, t] : last) val[t] = true;
  return val;
}

std::vector<BeliefTrack> AngleBlockTracks(const std::vector<BeliefTrack>& train,
                                          const std::vector<bool>& val, double lo, double hi) {
  std::vector<BeliefTrack> out;
  const double third = (hi - lo) / 3;
  for (size_t t = 0; t < train.size(); ++t) {
    if (val[t]) continue;
    const int block = train[t].label % 3;
    const double b0 = lo + block * third, b1 = block == 2 ? hi + 1 : b0 + third;
    BeliefTrack bt = train[t];
    bt.frames.clear();
    for (const auto& f : train[t].frames)
      if (f.angle < b0 || f.angle >= b1) bt.frames.push_back(f);
    if (bt.frames.size() >= 2) out.push_back(std::move(bt));
  }
  return out;
}

absl::StatusOr<ValidationReport> ValidateLstm(const ObjectModel& model,
                                              const std::vector<BeliefTrack>& train,
                                              const std::vector<Rollout>& rollouts,
                                              PolicyInput input, const LstmOptions& o,
                                              ValidationKind kind, int max_actions,
                                              int random_seeds, const BtsOptions& bts) {
  const std::vector<bool> val = ValidationSplit(train, model.num_labels(), kind, o.seed);
  std::vector<Rollout> fit, held;
  if (kind == ValidationKind::kAngleBlock) {
    double lo = INFINITY, hi = -INFINITY;
    for (const auto& t : train)
      for (const auto& f : t.frames) lo = std::min(lo, f.angle), hi = std::max(hi, f.angle);
    const std::vector<BeliefTrack> blocked = AngleBlockTracks(train, val, lo, hi);
    fit = RunBts(model, blocked, bts).rollouts;
    for (const Rollout& r : rollouts)
      if (val[r.root_track]) held.push_back(r);
  } else {
    for (const Rollout& r : rollouts) (val[r.root_track] ? held : fit).push_back(r);
  }
  std::vector<BeliefTrack> val_tracks;
  for (size_t t = 0; t < train.size(); ++t)
    if (val[t]) val_tracks.push_back(train[t]);
  ValidationReport rep;
  LstmTrainStats stats;
  auto m = std::make_shared<ObjectModel>(model);
  LearnedPolicy lp;
  lp.kind = LearnedPolicy::Kind::kLstm;
  lp.description = "validation LSTM";
  lp.lstm = std::make_shared<LstmWeights>(TrainLstmPolicy(
      fit, model.num_labels(), static_cast<int>(model.actions.size()), input, o, {}, &stats));
  rep.imitation_train = stats.imitation;
  rep.imitation_val = ImitationAccuracy(*lp.lstm, held);
  rep.epoch_loss = stats.epoch_loss;
  m->learned_policies["lstm-val"] = lp;
  std::shared_ptr<const ObjectModel> cm = m;
  for (int arm = 0; arm < kNumArms; ++arm) {
    for (const char* policy : {"lstm-val", "random", "sequential", "infogain"}) {
      EvalRow row;
      row.name = policy;
      row.model = cm;
      row.test = &val_tracks;
      row.policy = policy;
      absl::StatusOr<EvalResult> r =
          Evaluate(row, static_cast<Arm>(arm), max_actions, random_seeds);
      if (!r.ok()) return r.status();
      const std::string p = policy;
      (p == "random"       ? rep.random
       : p == "sequential" ? rep.sequential
       : p == "infogain"   ? rep.infogain
                           : rep.lstm)
          .push_back(r->mean);
    }
  }
  return rep;
}

}  // namespace rubi::aor::learn
