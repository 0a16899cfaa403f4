// Internal to the procedural dataset (procedural.h): the seeded toy objects
// of coloured 3-D primitives and their OpenCV renderer. Separate from
// procedural.cc only to keep both files short.
#ifndef RUBI_MODELS_AOR_LEARN_PROCEDURAL_TOY_H_
#define RUBI_MODELS_AOR_LEARN_PROCEDURAL_TOY_H_

#include <cmath>
#include <cstdint>
#include <vector>

#include "opencv2/core.hpp"

namespace rubi::aor::learn::procedural_internal {

using Vec3 = cv::Vec3d;

// A disc painted on a surface (drawn with its parent so depth sorting never
// hides it behind the face it lies on).
struct Disc {
  Vec3 centre, normal;
  double radius = 0.1;
  cv::Scalar colour;
};

struct Part {
  enum class Kind { kBox, kBall } kind = Kind::kBall;
  Vec3 centre;
  Vec3 half;  // box half extents; ball: radius in [0]
  cv::Scalar colour;
  int stripes[6] = {0, 0, 0, 0, 0, 0};  // per box face
  cv::Scalar stripe_colour;
  std::vector<Disc> discs[6];  // box: per face; ball: discs[0]
};

struct Toy {
  std::vector<Part> parts;
};

struct Canvas {
  cv::Mat bgr, mask;
  cv::Point2d centre;
  double scale;
  cv::Point Px(const Vec3& p) const {
    // 4 bits of sub-pixel precision for the anti-aliased drawing calls.
    return cv::Point(static_cast<int>(std::lround((centre.x + scale * p[0]) * 16)),
                     static_cast<int>(std::lround((centre.y - scale * p[1]) * 16)));
  }
};

// The toy of `object`: its family's shared shape plus the member's front
// features (families of `family_size` consecutive objects).
Toy MakeToy(uint64_t seed, int object, int family_size);

// Renders the toy at (yaw, tilt) into the canvas (painter's algorithm over
// box faces and balls by depth; +z points at the camera).
void RenderToy(const Toy& toy, double yaw, double tilt, Canvas& canvas);

}  // namespace rubi::aor::learn::procedural_internal

#endif  // RUBI_MODELS_AOR_LEARN_PROCEDURAL_TOY_H_
