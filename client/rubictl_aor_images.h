// rubictl run-images: the accuracy-vs-actions benchmark driven by IMAGES.
//
//   rubictl run-images --model M --tracks DATASET [--policy P1,P2] [--episodes N]
//                      [--max-steps K] [--seed S] [--csv FILE]
//
// DATASET is a track dataset (docs/aor-learning.md section 1: a directory with
// tracks.json, or the tracks.json itself), e.g. the COIL-20 benchmark that
// `rubi-train coil` writes. Episodes start at random frames of its test tracks
// (the same starts for every policy, so the comparison is paired); every
// observation sends the frame's image file (PNG/JPEG bytes as they are) and
// its bounding box, so the daemon's own image classifier makes each view
// belief. The next frame is the track's frame nearest to the action's target
// angle (GERMS-style simulation). The model must report accepts_images.
#ifndef RUBI_CLIENT_RUBICTL_AOR_IMAGES_H_
#define RUBI_CLIENT_RUBICTL_AOR_IMAGES_H_

#include <cstdint>
#include <string>

#include "CLI/CLI.hpp"
#include "client/rubi_client.h"

namespace rubi::client {

struct RunImagesArgs {
  std::string model, tracks, policies = "random,infogain,lstm-i3,dql", csv;
  int episodes = 200;
  int max_steps = 4;
  uint64_t seed = 1;
};

// Adds the run-images subcommand to `app`, writing its options into `args`.
CLI::App* AddRunImagesCommand(CLI::App& app, RunImagesArgs* args);
int CmdRunImages(RubiClient& client, const RunImagesArgs& args);

}  // namespace rubi::client

#endif  // RUBI_CLIENT_RUBICTL_AOR_IMAGES_H_
