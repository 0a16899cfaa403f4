// One DAOR training seed end to end, shared by rubi-train-daor and
// `rubi-train all` (which links rubi_daor when CMake finds Torch and defines
// RUBI_HAVE_DAOR): train (daor.h), export the model directory rubid serves,
// and evaluate it through the serving side - the exported CNN
// (observation_classifier.json, Eigen, as rubid runs it) on every test image,
// then rubi::aor::Episode on the exported directory. No libtorch headers here.
#ifndef RUBI_MODELS_DAOR_DAOR_RUN_H_
#define RUBI_MODELS_DAOR_DAOR_RUN_H_

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "models/aor_learn/dataset.h"
#include "models/aor_learn/eval.h"
#include "models/aor_learn/learners.h"
#include "models/daor/daor_options.h"

namespace rubi::aor::daor {

// The rows every DAOR run reports (DaorSeedRun::results, per arm, in this
// order): DAOR itself, then baselines on the same CNN.
inline constexpr const char* kDaorRow = "DAOR (Q-net on the eq. 5.9 state, Dirichlet)";
inline constexpr const char* kDaorRandomDirichletRow = "DAOR CNN, random, Dirichlet";
inline constexpr const char* kDaorRandomNbRow = "DAOR CNN, random, naive Bayes";
inline constexpr const char* kDaorSequentialNbRow = "DAOR CNN, sequential, naive Bayes";
// The DAOR row with revisits allowed (DaorEvalOptions::steps).
inline constexpr const char* kDaorRevisitsRow = "DAOR (Q-net, Dirichlet), revisits";

struct DaorEvalOptions {
  int max_actions = 5;  // actions per test episode (non-repeated visits)
  int eval_seeds = 3;   // seeds of the random-policy rows
  // > 0: also the DAOR row with revisits allowed for 0..steps actions (table
  // 4.2's protocol), into DaorSeedRun::steps.
  int steps = 0;
};

struct DaorSeedRun {
  // Arm 0's rows (kDaorRow ... kDaorSequentialNbRow), then arm 1's.
  std::vector<learn::EvalResult> results;
  std::vector<learn::EvalResult> steps;  // kDaorRevisitsRow per arm (steps > 0)
  double train_seconds = 0, warmup_seconds = 0, joint_seconds = 0, eval_seconds = 0;
  double train_accuracy = 0;  // single view, training frames, after training
  std::string timing;         // one markdown bullet with the times above
};

// Trains DAOR on `ds` with `o` (its seed), writes the model directory `dir`
// (with its MODEL_CARD.md) and evaluates it from the files written. Errors:
// CheckDaorDataset's (before training), TrainDaor's, saving and loading the
// directory, evaluation.
absl::StatusOr<DaorSeedRun> TrainAndEvaluateDaor(const learn::TrackDataset& ds,
                                                 const DaorOptions& o,
                                                 const std::filesystem::path& dir,
                                                 const DaorEvalOptions& e,
                                                 const learn::Progress& progress = {});

// For choices on validation data (never the test set): the dataset's
// training tracks only, the last training grasp of every (object, arm) moved
// into the test split (its evaluation split); the real test tracks dropped.
// FailedPrecondition when some (object, arm) has fewer than 2 training grasps.
absl::StatusOr<learn::TrackDataset> DaorValidationSplit(const learn::TrackDataset& ds);

}  // namespace rubi::aor::daor

#endif  // RUBI_MODELS_DAOR_DAOR_RUN_H_
