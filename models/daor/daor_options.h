// DAOR's training options and the dataset check, without libtorch's headers:
// rubi-train (which links rubi_daor only when CMake finds Torch) and
// daor_run.h include this; daor.h has the network.
#ifndef RUBI_MODELS_DAOR_DAOR_OPTIONS_H_
#define RUBI_MODELS_DAOR_DAOR_OPTIONS_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "models/aor_learn/dataset.h"

namespace rubi::aor::daor {

struct DaorOptions {
  int crop = 64;               // network input side (64 .. 96)
  int warmup_epochs = 8;       // classification-only passes before the joint phase
  int iterations = 100;        // joint iterations (each: `episodes` sequences)
  int episodes = 16;           // interaction sequences per iteration
  int episode_actions = 5;     // actions per sequence (thesis: 5)
  int batch = 128;             // warm-up minibatch (thesis: 128)
  double lr = 2e-3;            // Adam, network weights
  double alpha_lr = 1e-2;      // Adam, log alpha
  double weight_decay = 1e-4;  // L2 on the network weights
  double gamma = 0.9;          // discount of eq. 5.3
  double epsilon_start = 0.9, epsilon_end = 0.1;
  // Share of the TD error's gradient (eq. 5.10) that reaches the CNN through
  // the view belief B in the joint phase: 1 = eq. 5.10 as written, 0 = the
  // CNN learns from the cross entropy only (the Q-network still from TD).
  // 0 chosen on held-out training grasps among 1, 0.1, 0 (rubi-train-daor
  // --validate; docs/aor-results.md, DAOR): with 1 the cross entropy rose in
  // the joint phase and single-view accuracy fell.
  double td_into_cnn = 0.0;
  int min_frames_per_label = 16;  // CheckDaorDataset's floor
  uint64_t seed = 1;
  int threads = 2;
  std::string name = "coil20-daor";
};

// FailedPrecondition naming the label and the count when some label has
// fewer than min_frames_per_label training frames, a training track has
// fewer than 2 frames, or crop is outside 16 .. 96 (InvalidArgument).
absl::Status CheckDaorDataset(const learn::TrackDataset& ds, const DaorOptions& o);

}  // namespace rubi::aor::daor

#endif  // RUBI_MODELS_DAOR_DAOR_OPTIONS_H_
