// Policy choices are made on a validation split of the training tracks, never
// on the test set: one training grasp per (object, arm) is held out, an LSTM
// is trained on the rollouts rooted in the other grasps, and both it and the
// random policy are run through the core's Episode on the held-out grasps'
// out-of-fold beliefs (the same path the test benchmark takes).
#ifndef RUBI_MODELS_AOR_LEARN_VALIDATION_H_
#define RUBI_MODELS_AOR_LEARN_VALIDATION_H_

#include <vector>

#include "absl/status/statusor.h"
#include "models/aor/object_model.h"
#include "models/aor/tracks.h"
#include "models/aor_learn/learners.h"

namespace rubi::aor::learn {

enum class ValidationKind {
  kGrasps,   // the last training track of each (label, arm): seen objects and views
  kObjects,  // every training track of 40% of the objects (seeded): novel objects and
             // so novel (object, view) pairs, as the test set's novel views are
};
// true = validation track.
std::vector<bool> ValidationSplit(const std::vector<BeliefTrack>& train, int num_labels,
                                  ValidationKind kind, uint64_t seed);

struct ValidationReport {
  // [arm][0..max_actions], mean accuracy over every held-out start.
  std::vector<std::vector<double>> lstm, random;
  double imitation_train = 0, imitation_val = 0;  // ImitationAccuracy
  std::vector<double> epoch_loss;
};

absl::StatusOr<ValidationReport> ValidateLstm(const ObjectModel& model,
                                              const std::vector<BeliefTrack>& train,
                                              const std::vector<Rollout>& rollouts,
                                              PolicyInput input, const LstmOptions& o,
                                              ValidationKind kind, int max_actions,
                                              int random_seeds);

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_VALIDATION_H_
