// Validation split of the training tracks for policy choices.
#include "models/aor_learn/validation.h"

#include <algorithm>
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
  std::map<std::pair<int, int>, size_t> last;
  for (size_t t = 0; t < train.size(); ++t) {
    last[{train[t].label, static_cast<int>(train[t].arm)}] = t;
  }
  std::vector<bool> val(train.size(), false);
  for (const auto& [key, t] : last) val[t] = true;
  return val;
}

absl::StatusOr<ValidationReport> ValidateLstm(const ObjectModel& model,
                                              const std::vector<BeliefTrack>& train,
                                              const std::vector<Rollout>& rollouts,
                                              PolicyInput input, const LstmOptions& o,
                                              ValidationKind kind, int max_actions,
                                              int random_seeds) {
  const std::vector<bool> val = ValidationSplit(train, model.num_labels(), kind, o.seed);
  std::vector<Rollout> fit, held;
  for (const Rollout& r : rollouts) (val[r.root_track] ? held : fit).push_back(r);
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
    for (const char* policy : {"lstm-val", "random"}) {
      EvalRow row;
      row.name = policy;
      row.model = cm;
      row.test = &val_tracks;
      row.policy = policy;
      absl::StatusOr<EvalResult> r =
          Evaluate(row, static_cast<Arm>(arm), max_actions, random_seeds);
      if (!r.ok()) return r.status();
      (std::string(policy) == "random" ? rep.random : rep.lstm).push_back(r->mean);
    }
  }
  return rep;
}

}  // namespace rubi::aor::learn
