// Policy choices are made on a validation split of the training tracks, never
// on the test set: tracks are held out (ValidationKind), an LSTM is trained on
// rollouts that do not see them, and it, random, sequential and infogain are
// run through the core's Episode on the held-out tracks' out-of-fold beliefs
// (the same path the test benchmark takes).
#ifndef RUBI_MODELS_AOR_LEARN_VALIDATION_H_
#define RUBI_MODELS_AOR_LEARN_VALIDATION_H_

#include <vector>

#include "absl/status/statusor.h"
#include "models/aor/object_model.h"
#include "models/aor/tracks.h"
#include "models/aor_learn/learners.h"

namespace rubi::aor::learn {

enum class ValidationKind {
  kGrasps,      // the last training track of each (label, arm): seen objects and views
  kObjects,     // every training track of 40% of the objects (seeded): novel objects and
                // so novel (object, view) pairs, as the test set's novel views are
  kAngleBlock,  // the kGrasps tracks, but the policy learns from BTS rerun on the other
                // tracks with one third of the wrist range removed per object (block
                // label % 3): a third of each validation track shows views of its object
                // that no training rollout saw, at wrist angles it knows - the test
                // set's novelty (same angles, other views). See AngleBlockTracks.
};
// true = validation track.
std::vector<bool> ValidationSplit(const std::vector<BeliefTrack>& train, int num_labels,
                                  ValidationKind kind, uint64_t seed);

struct ValidationReport {
  // [arm][0..max_actions], mean accuracy over every held-out start.
  std::vector<std::vector<double>> lstm, random, sequential, infogain;
  double imitation_train = 0, imitation_val = 0;  // ImitationAccuracy
  std::vector<double> epoch_loss;
};

// kAngleBlock's training side: `train` without the validation tracks, each
// track without the frames in its object's held-out third of [lo, hi].
std::vector<BeliefTrack> AngleBlockTracks(const std::vector<BeliefTrack>& train,
                                          const std::vector<bool>& val, double lo, double hi);

// kAngleBlock reruns BTS (options `bts`) on AngleBlockTracks; the other kinds
// use `rollouts` (BTS on every training track) split by root track.
absl::StatusOr<ValidationReport> ValidateLstm(const ObjectModel& model,
                                              const std::vector<BeliefTrack>& train,
                                              const std::vector<Rollout>& rollouts,
                                              PolicyInput input, const LstmOptions& o,
                                              ValidationKind kind, int max_actions,
                                              int random_seeds, const BtsOptions& bts = {});

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_VALIDATION_H_
