// The images rubi-loadgen's robots send: encoded files from a directory, or
// frames drawn in-process when there is none.
//
// LoadFrames walks `dir` recursively in name order and keeps up to
// `max_frames` images spread evenly over the sorted list. JPEG and PNG files
// are sent byte for byte (rubid decodes them itself); PGM/PPM/BMP files (the
// ORL faces are PGM) are decoded with OpenCV and re-encoded as PNG, since
// rubid takes only JPEG or PNG encoded. NOT_FOUND when the directory holds no
// usable image.
//
// SyntheticFrames draws `count` 640x480 scenes (a gradient background and a
// few face-like ellipses with eyes and a mouth, different per frame from
// `seed`) and encodes them as JPEG (quality 85): the camera-sized input when
// no real images are around. Whether rubid finds faces in them is not the
// point: every frame still goes through decode and detection.
//
// ComposeScenes turns single-face images into classroom scenes: `faces`
// (2..4) images side by side on a 640x480 grey canvas, each scaled to fit a
// 300x220 cell, the same children for `steps` consecutive frames while they
// drift right and down by up to steps/2 px and back (a smooth motion, so
// rubid's face tracks follow them). Scene k holds images k*faces ..
// k*faces + faces - 1 of `singles`; at most `max_scenes` scenes. JPEG
// (quality 90), scene-major: frame j of scene k is encoded[k * steps + j], and
// scene_frames = steps. InvalidArgument when fewer than `faces` images decode.
#ifndef RUBI_LOADTEST_LOADGEN_FRAMES_H_
#define RUBI_LOADTEST_LOADGEN_FRAMES_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace rubi::loadgen {

struct FrameSet {
  std::vector<std::string> encoded;  // JPEG or PNG bytes
  std::string source;                // for the report, e.g. "40 files from DIR (…)"
  int scene_frames = 0;              // > 0: scenes of this many frames (ComposeScenes)
};

absl::StatusOr<FrameSet> LoadFrames(const std::string& dir, int max_frames);
FrameSet SyntheticFrames(int count, uint64_t seed);
absl::StatusOr<FrameSet> ComposeScenes(const FrameSet& singles, int faces, int steps,
                                       int max_scenes);

}  // namespace rubi::loadgen

#endif  // RUBI_LOADTEST_LOADGEN_FRAMES_H_
