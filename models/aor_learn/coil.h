// COIL-20 -> a GERMS-like image track benchmark (docs/aor-learning.md,
// ../shared/docs/algorithms.md section 10).
//
// COIL-20 has 72 turntable views (5 degrees apart) of 20 objects on black.
// A test track never shows a view a training track shows; two ways (CoilSplit):
//   - kRotatedGrasps (default): each grasp holds the object at its own
//     rotation, as a hand-over does. A wrist sweep over [0, pi] turns the
//     object by 180 degrees in 18 frames 10 degrees apart, starting at a random
//     view: training grasps use the even views, test grasps the odd ones (5
//     degrees between a test view and the nearest view of that object any
//     training grasp could show; parts of an object no training grasp covered
//     are wholly new).
//   - kAngularRange: views 0-175 degrees are every training grasp's sweep,
//     180-355 every test grasp's (36 frames, pi / 35 apart). Every grasp maps
//     wrist angle to view the same way, and the test half is the object's
//     other side: where a policy should look is learnt on views the test never
//     shows (docs/aor-results.md).
// Per object and arm there are `train_grasps` training tracks and
// `test_grasps` test tracks; a grasp is one draw of nuisances:
//   - the object (scaled to `object_scale` +- 8% of the image, shifted a few
//     pixels per grasp and jittered per frame) pasted on a crop of a real photo
//     (the opencv-doc sample images; training and test grasps use disjoint
//     photos; procedural clutter when none is installed);
//   - a gripper bar over the object from the arm's side (left arm: from the
//     left, right arm: from the right, plus a finger from the top for the
//     right arm) whose width depends on the wrist angle only - identical for
//     every grasp: `occluder_min` of the object width mid-range rising to
//     `occluder_max` at both ends;
//   - per-grasp contrast / brightness and per-frame Gaussian noise.
// Everything is drawn from cv::RNG seeded with (seed, track index): the same
// seed gives byte-identical images.
#ifndef RUBI_MODELS_AOR_LEARN_COIL_H_
#define RUBI_MODELS_AOR_LEARN_COIL_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "models/aor_learn/dataset.h"
#include "opencv2/core.hpp"

namespace rubi::aor::learn {

enum class CoilSplit { kRotatedGrasps, kAngularRange };

struct CoilOptions {
  CoilSplit split = CoilSplit::kRotatedGrasps;
  std::filesystem::path coil_dir;
  std::filesystem::path out_dir;  // dataset directory to create
  uint64_t seed = 1;
  int num_objects = 20;  // the first n objects
  int train_grasps = 4;  // per object and arm (kAngularRange: 3 and 2 before)
  int test_grasps = 3;
  int image_size = 96;
  double object_scale = 0.4;
  double occluder_min = 0.2;
  double occluder_max = 0.85;
  double noise_sigma = 40.0;
  // Photo directory for clutter; empty: the opencv-doc samples if installed.
  std::filesystem::path photo_dir;
};

// One grasp's wrist sweep over COIL's 72 views: frame k (wrist angle
// k * pi / (frames - 1)) shows view (first_view + step * k) mod 72.
struct CoilSweep {
  int first_view = 0, step = 1, frames = 36;
};
// kRotatedGrasps: a random first view, even for training grasps, odd for test
// grasps, step 2, 18 frames. kAngularRange: view 0 (train) or 36 (test), step
// 1, 36 frames; `rng` untouched.
CoilSweep DrawCoilSweep(const CoilOptions& o, Split split, cv::RNG& rng);

// Occluded share of the object's width at wrist angle `angle` in [0, pi].
double OccluderFraction(const CoilOptions& o, double angle);

// Writes out_dir/tracks.json and out_dir/img/*.png and returns the dataset.
// NotFound naming the file when a COIL image is missing.
absl::StatusOr<TrackDataset> BuildCoilDataset(const CoilOptions& options);

// The clutter photos found (for the documentation and the model card).
std::vector<std::filesystem::path> ClutterPhotos(const CoilOptions& options);

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_COIL_H_
