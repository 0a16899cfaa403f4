// Belief tracks: recordings of the robot rotating one object through its wrist
// range, kept as the per-view beliefs its classifier produced at each frame
// rather than as images. They drive GERMS-style simulation of actions: the
// observation after moving to target angle t is the frame of the same track
// whose angle is nearest to t (dissertation ch. 4).
//
// File format (docs/belief-tracks.md): CSV with the header
//   track,label,arm,angle,p0,p1,...,p{C-1}
// one row per frame, label = label name, arm = left|right, angle in radians,
// p* the belief over the model's labels in label order. Rows of one track
// must be contiguous and agree on label and arm. Readers resolve label names
// against the model's label list, so the file never fixes label order alone.
// Errors name the file and the 1-based line.
#ifndef RUBI_MODELS_AOR_TRACKS_H_
#define RUBI_MODELS_AOR_TRACKS_H_

#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "models/aor/object_model.h"

namespace rubi::aor {

struct BeliefFrame {
  double angle = 0.0;
  std::vector<float> belief;
};

struct BeliefTrack {
  std::string id;
  int label = 0;
  Arm arm = Arm::kRight;
  std::vector<BeliefFrame> frames;  // sorted by angle, never empty once read

  // Index of the frame whose angle is nearest to `angle` (ties: the lower
  // angle). Requires a non-empty track.
  size_t NearestFrame(double angle) const;
  // GERMS-style action simulation: the frame observed after moving to
  // `target_angle`.
  const BeliefFrame& Observe(double target_angle) const {
    return frames[NearestFrame(target_angle)];
  }
};

// Reads a track file. `labels` is the model's label list: it maps the label
// column to indices and fixes the belief length (InvalidArgument when the
// header's p-column count differs). NotFound when the file is missing.
absl::StatusOr<std::vector<BeliefTrack>> ReadBeliefTracks(const std::filesystem::path& path,
                                                          const std::vector<std::string>& labels);

// Writes `tracks` (frames in stored order; beliefs of length labels.size()).
absl::Status WriteBeliefTracks(const std::filesystem::path& path,
                               const std::vector<std::string>& labels,
                               const std::vector<BeliefTrack>& tracks);

}  // namespace rubi::aor

#endif  // RUBI_MODELS_AOR_TRACKS_H_
