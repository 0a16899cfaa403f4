// Image track datasets for training active object recognition
// (docs/aor-learning.md). A dataset is a directory with `tracks.json`:
//   {"labels": ["obj1", ...],
//    "arm_range": {"left": [0, 3.14159], "right": [0, 3.14159]},   (optional)
//    "tracks": [{"id": "obj1_L_g0", "label": "obj1", "arm": "left",
//                "split": "train" | "test",
//                "frames": [{"image": "img/obj1_L_g0_00.png", "angle": 0.0,
//                            "bbox": [x, y, w, h]}, ...]}, ...]}   (bbox optional)
// Image paths are relative to the dataset directory. One track is one grasp:
// the robot rotating one object through its wrist range. Frames are sorted by
// angle on reading.
//
// ReadTrackDataset checks the structure (unique labels, known arm and split,
// finite in-range angles, >= 2 frames per track, every test label also in
// training) and, with check_images, that every image exists and decodes. Every
// error names the file (and track / frame) and the problem.
#ifndef RUBI_MODELS_AOR_LEARN_DATASET_H_
#define RUBI_MODELS_AOR_LEARN_DATASET_H_

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "models/aor/object_model.h"
#include "opencv2/core.hpp"

namespace rubi::aor::learn {

struct ImageFrame {
  std::string image;  // relative to the dataset directory
  double angle = 0.0;
  std::optional<cv::Rect> bbox;
};

enum class Split { kTrain, kTest };

struct ImageTrack {
  std::string id;
  int label = 0;
  Arm arm = Arm::kRight;
  Split split = Split::kTrain;
  std::vector<ImageFrame> frames;  // sorted by angle

  // GERMS-style action simulation: the frame whose angle is nearest to
  // `angle` (ties: the lower angle).
  size_t NearestFrame(double angle) const;
};

struct TrackDataset {
  std::filesystem::path dir;
  std::vector<std::string> labels;
  std::array<AngleRange, kNumArms> arm_range;
  std::vector<ImageTrack> tracks;

  std::filesystem::path ImagePath(const ImageFrame& f) const { return dir / f.image; }
};

absl::StatusOr<TrackDataset> ReadTrackDataset(const std::filesystem::path& dir,
                                              bool check_images = true);
// Writes tracks.json into dataset.dir (images must already be there).
absl::Status WriteTrackDataset(const TrackDataset& dataset);

// For the synthetic datasets: an empty track of object `label` (named `name`) seen in `arm`, grasp
// `grasp` of its split, with the id "<name>_<L|R>_<train|test><grasp>".
ImageTrack NewGraspTrack(const std::string& name, int label, Arm arm, Split split, int grasp);

// For the synthetic datasets' clutter: draws `count` filled shapes of random colour on the square
// `m`, alternating ellipses (semi-axes 3 .. side / ellipse_div) and rectangles (sides
// rect_min .. side / rect_div), all drawn from `rng` in a fixed order (seeded outputs stay the
// same).
void ScatterShapes(cv::Mat& m, int count, int rect_min, int rect_div, int ellipse_div,
                   cv::RNG& rng);

// For the synthetic datasets (COIL adapter, procedural objects): adds Gaussian sensor noise of
// `noise_sigma` grey levels drawn from `rng` to `frame`, writes it losslessly as
// <dir>/img/<track.id>_<k>.png and appends it to `track` with its angle and box.
// Internal (naming the file) when the image cannot be written.
absl::Status AppendNoisyFrame(cv::Mat frame, double noise_sigma, cv::RNG& rng,
                              const std::filesystem::path& dir, int k, double angle,
                              const cv::Rect& box, ImageTrack& track);

// Loads a frame's image as 8-bit BGR; DataLoss / NotFound naming the file.
absl::StatusOr<cv::Mat> LoadFrameImage(const TrackDataset& dataset, const ImageFrame& frame);

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_DATASET_H_
