// A simulated active-recognition world, so the daemon, the client and the
// demo can run end to end before a trained model exists. Everything a model
// made from it serves is labelled "simulated" (provenance and MODEL_CARD.md).
//
// Generative process (deterministic for a seed on a given standard library;
// std::gamma_distribution is implementation-defined):
//   - C objects with toy names; each has 1-3 "sibling" objects it is easily
//     confused with.
//   - Per object and arm a smooth distinctiveness profile d(theta) over the
//     wrist range [0, pi]: a sum of three random low-frequency cosines,
//     min-max normalised, squared (few angles are very informative, most are
//     not) and mapped to [0.05, 0.9], then damped by a gripper-occlusion
//     factor that is the same for every grasp (heavy at both range ends).
//   - Per track a nuisance: an angle shift of the profile, a quality factor
//     on d and a concentration factor (test tracks get larger nuisances, as
//     GERMS's hand-overs were harder than its fixed grasps).
//   - Per frame (every ~pi/64, jittered) a view belief from
//     Dirichlet(kappa * m), m = d * onehot(true) + (1 - d) * (w * siblings +
//     (1 - w) * uniform), smoothed with the previous frame's belief (views of
//     adjacent angles look alike).
// BuildSimModel computes the ObjectModel from the train tracks only: per-arm
// observation model (empirical P(argmax | true, angle bin), Laplace-smoothed)
// and Dirichlet parameters per (slot, object) fitted on beliefs reached in
// that slot. No learned policies.
#ifndef RUBI_MODELS_AOR_SIM_H_
#define RUBI_MODELS_AOR_SIM_H_

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "models/aor/object_model.h"
#include "models/aor/tracks.h"

namespace rubi::aor {

struct SimOptions {
  int num_objects = 20;
  uint64_t seed = 1;
  int train_tracks_per_arm = 4;  // per object and arm
  int test_tracks_per_arm = 2;
  int frame_steps = 64;  // frames every pi / frame_steps (frame_steps + 1 per track)
  int observation_bins = 16;
  double concentration = 8.0;  // kappa of the per-view Dirichlet
  bool fit_dirichlet = true;
  int dirichlet_samples = 120;  // beliefs per (slot, object) fed to the fit
  int dirichlet_iterations = 200;
  std::string model_name = "sim-toys";
};

struct SimWorld {
  std::vector<std::string> labels;
  std::vector<BeliefTrack> train;
  std::vector<BeliefTrack> test;
};

// Toy-like label names ("teddy_bear", "giraffe", ...), unique, for n objects.
std::vector<std::string> ToyNames(int n);

// InvalidArgument for out-of-range options (message names the option).
absl::StatusOr<SimWorld> GenerateSimWorld(const SimOptions& options);

// Share of frames whose belief's argmax is the track's label.
double SingleViewAccuracy(const std::vector<BeliefTrack>& tracks);

using ProgressFn = std::function<void(std::string_view)>;

// Builds (and validates) the model from world.train. `progress` gets a line
// now and then during the Dirichlet fit; may be empty.
absl::StatusOr<ObjectModel> BuildSimModel(const SimWorld& world, const SimOptions& options,
                                          const ProgressFn& progress = {});

// MODEL_CARD.md text: says "simulated", the generator, the options and seed,
// and the measured single-view accuracies.
std::string SimModelCard(const SimWorld& world, const SimOptions& options);

}  // namespace rubi::aor

#endif  // RUBI_MODELS_AOR_SIM_H_
