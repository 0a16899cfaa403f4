// Importer for recordings in the GERMS layout (Malmir et al. 2015: RUBI
// rotating 136 soft toys in its left and right gripper, per-frame wrist joint
// angle and object bounding box, train/test sessions) into the track dataset
// format (dataset.h, docs/aor-learning.md "GERMS import").
//
// We have no GERMS copy to check against, so the layout is an explicit
// assumption (a published copy that differs needs a small conversion into
// it); the importer is strict and every error names the file and line:
//
//   GERMS_DIR/
//     train.txt, test.txt        one track per line: "<arm>/<track> <label>"
//                                (whitespace separated; '#' comments and blank
//                                lines ignored); <arm> is left or right
//     <arm>/<track>/annotations.csv
//         header, then one row per frame; columns by name, any order:
//           frame        integer frame index >= 0 (required, unique)
//           wrist_angle  the wrist joint angle, any unit (required, finite)
//           x, y, w, h   bounding box in pixels (optional: all four or none)
//           image        image file relative to the track directory
//                        (optional; default frames/<frame, 6 digits>.png or
//                        .jpg, whichever exists)
//     <arm>/<track>/frames/000000.png ...
//
// Angles: each arm's observed [min, max] wrist angle (over both lists) is
// mapped linearly onto [0, pi] - GERMS rotates every object through 180
// degrees - so raw servo units and degrees work as well as radians. Frames
// are sorted by angle (the reader's contract).
//
// Checked (InvalidArgument "<file>:<line>: ..." unless noted): a list line
// without exactly two fields, an arm other than left/right, a track listed
// twice; a missing annotation file (NotFound), a header without `frame` or
// `wrist_angle`, a partial box (some of x, y, w, h), a row with the wrong
// number of fields, a frame index that is not an integer or repeats, an angle
// that is not a finite number (NaN, inf, text), a box with no area or outside
// its image; a track with no frames or one frame (after --frame-step); a
// missing image (NotFound) or one that does not decode (DataLoss); an arm
// whose frames all have one angle. Then the written tracks.json goes through
// ReadTrackDataset (test labels absent from training, no test tracks, ...).
#ifndef RUBI_MODELS_AOR_LEARN_GERMS_H_
#define RUBI_MODELS_AOR_LEARN_GERMS_H_

#include <filesystem>
#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "models/aor_learn/dataset.h"

namespace rubi::aor::learn {

struct GermsImportOptions {
  std::filesystem::path germs_dir;
  std::filesystem::path out_dir;  // gets tracks.json (and img/ with max_side)
  int frame_step = 1;             // keep every n-th annotated frame (GERMS: 30 fps)
  // > 0: write PNG copies whose longer side is at most this (boxes scaled
  // alike) into out_dir/img; 0: tracks.json references the original images.
  int max_side = 0;
};

absl::StatusOr<TrackDataset> ImportGerms(
    const GermsImportOptions& o, const std::function<void(const std::string&)>& progress = {});

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_GERMS_H_
