// Procedural objects: a GERMS-like image track dataset that a fresh machine
// can build without any downloaded data (docs/aor-learning.md, "Procedural
// objects"). `rubi-train make-procedural` writes it; the demo trains on it
// when ../shared (COIL-20) is absent.
//
// Each object is a seeded "toy" of coloured 3-D primitives (a body box or
// ball, parts such as heads, ears, legs and fins, surface discs and stripes)
// rendered with OpenCV under an orthographic camera, painter-sorted by depth,
// lit by one light. The wrist angle rotates the object about its vertical
// axis, so a disc on one side shows only from some angles. Objects come in
// families of `family_size`: members share body and parts and differ only in
// a few features on one side, so from the other side they look alike and a
// single view cannot tell them apart - moving the wrist can.
//
// Per object and arm there are `train_grasps` training and `test_grasps` test
// tracks of `frames` frames each, wrist angle k * pi / (frames - 1) in [0, pi]
// (strictly increasing). A grasp is one draw of nuisances: where the object
// sits in the gripper (its rotation offset about the vertical axis, drawn
// fresh for every grasp, so test grasps show views of other phase than the
// training grasps, plus a tilt), its scale and position, a clutter
// background (a crop of an opencv-doc sample photo - training and test
// grasps use disjoint photos - or procedural noise when none is installed),
// per-frame jitter and Gaussian sensor noise. A gripper bar from the arm's
// side covers part of the object; its width depends on the wrist angle only.
//
// Determinism: the object shapes come from cv::RNG(seed, object) and the
// nuisances from cv::RNG(seed, track index), so the same options give
// byte-identical images and tracks.json, and an object looks the same
// whatever the number of grasps or frames.
#ifndef RUBI_MODELS_AOR_LEARN_PROCEDURAL_H_
#define RUBI_MODELS_AOR_LEARN_PROCEDURAL_H_

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "models/aor_learn/dataset.h"
#include "opencv2/core.hpp"

namespace rubi::aor::learn {

struct ProceduralOptions {
  std::filesystem::path out_dir;  // dataset directory to create
  uint64_t seed = 1;
  int num_objects = 16;  // 2..200
  int family_size = 2;   // objects per look-alike family (1 = all distinct)
  int train_grasps = 3;  // per object and arm
  int test_grasps = 2;
  int frames = 36;  // per track, >= 2
  int image_size = 96;
  double noise_sigma = 30.0;
  double max_tilt = 0.15;      // radians, per grasp
  double frame_wobble = 0.12;  // radians of tilt, per frame
  double occluder_min = 0.15;  // share of the object width covered mid-range
  double occluder_max = 0.55;  // ... and at both ends of the range
  // Clutter photos; empty: the opencv-doc samples if installed. A directory
  // without the photos gives procedural noise (logged by the caller).
  std::filesystem::path photo_dir;
};

// Checks the options (InvalidArgument naming the field, value and limit).
absl::Status ValidateProceduralOptions(const ProceduralOptions& o);

// One rendered view of object `object` at rotation `yaw` (radians about the
// vertical axis) and `tilt`, `size` x `size` pixels on black, and its mask.
// Exposed for tests: the same (seed, object, yaw) gives the same pixels.
struct ProceduralView {
  cv::Mat bgr;   // CV_8UC3
  cv::Mat mask;  // CV_8UC1, 255 where the object is
};
ProceduralView RenderProceduralObject(uint64_t seed, int object, int family_size, double yaw,
                                      double tilt, int size);

// The clutter photos that will be used (empty: procedural noise).
std::vector<std::filesystem::path> ProceduralPhotos(const ProceduralOptions& o);

// Writes out_dir/tracks.json and out_dir/img/*.png and returns the dataset.
// `progress` (optional) gets a line with elapsed time and ETA now and then.
absl::StatusOr<TrackDataset> BuildProceduralDataset(
    const ProceduralOptions& o, const std::function<void(const std::string&)>& progress = {});

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_PROCEDURAL_H_
