// Toy objects of coloured primitives and their renderer (procedural_toy.h).
#include "models/aor_learn/procedural_toy.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "opencv2/imgproc.hpp"

namespace rubi::aor::learn::procedural_internal {
namespace {

cv::Scalar RandomColour(cv::RNG& rng) {
  // Saturated colours spread over grey levels (the classifier sees grey).
  const double h = rng.uniform(0.0, 180.0), v = rng.uniform(70.0, 255.0);
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(h, rng.uniform(120.0, 255.0), v)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  const cv::Vec3b c = bgr.at<cv::Vec3b>(0, 0);
  return cv::Scalar(c[0], c[1], c[2]);
}

// Box face f: outward normal and the 4 corners (counter-clockwise seen from
// outside) in the box's own frame.
void BoxFace(const Vec3& h, int f, Vec3* normal, Vec3 corners[4]) {
  const int axis = f / 2;
  const double sign = f % 2 == 0 ? 1.0 : -1.0;
  const int u = (axis + 1) % 3, v = (axis + 2) % 3;
  Vec3 n(0, 0, 0);
  n[axis] = sign;
  *normal = n;
  const double su[4] = {-1, 1, 1, -1}, sv[4] = {-1, -1, 1, 1};
  for (int k = 0; k < 4; ++k) {
    Vec3 p(0, 0, 0);
    p[axis] = sign * h[axis];
    p[u] = su[k] * h[u];
    p[v] = sv[k] * h[v];
    corners[k] = p;
  }
}

// A point on box face f at face coordinates (a, b) in [-1, 1].
Vec3 OnBoxFace(const Part& p, int f, double a, double b) {
  const int axis = f / 2, u = (axis + 1) % 3, v = (axis + 2) % 3;
  Vec3 q(0, 0, 0);
  q[axis] = (f % 2 == 0 ? 1.0 : -1.0) * p.half[axis];
  q[u] = a * p.half[u];
  q[v] = b * p.half[v];
  return q;
}

void AddDisc(Part& body, int face, double a, double b, double radius, cv::Scalar colour) {
  Disc d;
  d.radius = radius;
  d.colour = colour;
  if (body.kind == Part::Kind::kBox) {
    Vec3 n, c[4];
    BoxFace(body.half, face, &n, c);
    d.normal = n;
    d.centre = OnBoxFace(body, face, a, b);
    body.discs[face].push_back(d);
  } else {
    // Face index picks a side (0 +x, 1 -x, 4 +z, 5 -z); (a, b) tilt the direction.
    Vec3 n(0, 0, 0);
    n[face / 2] = face % 2 == 0 ? 1.0 : -1.0;
    const int u = (face / 2 + 1) % 3, v = (face / 2 + 2) % 3;
    n[u] += 0.5 * a;
    n[v] += 0.5 * b;
    n = cv::normalize(n);
    d.normal = n;
    d.centre = n * body.half[0];
    body.discs[0].push_back(d);
  }
}

cv::Matx33d Rotation(double yaw, double tilt) {
  const double cy = std::cos(yaw), sy = std::sin(yaw), ct = std::cos(tilt), st = std::sin(tilt);
  const cv::Matx33d ry(cy, 0, sy, 0, 1, 0, -sy, 0, cy);
  const cv::Matx33d rx(1, 0, 0, 0, ct, -st, 0, st, ct);
  return rx * ry;
}

cv::Scalar Shade(const cv::Scalar& c, double k) {
  return cv::Scalar(std::min(255.0, c[0] * k), std::min(255.0, c[1] * k),
                    std::min(255.0, c[2] * k));
}

void DrawDisc(Canvas& canvas, const cv::Matx33d& R, const Vec3& origin, const Disc& d) {
  const Vec3 n = R * d.normal;
  if (n[2] <= 0.05) return;  // facing away
  const Vec3 c = R * (origin + d.centre);
  const double angle = std::atan2(-n[1], n[0]) * 180.0 / std::numbers::pi;
  const cv::Size axes(static_cast<int>(std::lround(16 * canvas.scale * d.radius * n[2])),
                      static_cast<int>(std::lround(16 * canvas.scale * d.radius)));
  cv::ellipse(canvas.bgr, canvas.Px(c), axes, angle, 0, 360, d.colour, -1, cv::LINE_AA, 4);
}

}  // namespace

// The family's shared shape, then the member's own features on the front
// (+z face of the body).
Toy MakeToy(uint64_t seed, int object, int family_size) {
  const int family = object / family_size, member = object % family_size;
  cv::RNG rng(seed * 2654435761ULL + static_cast<uint64_t>(family) * 40503ULL + 11);
  Toy toy;
  Part body;
  const bool box_body = rng.uniform(0.0, 1.0) < 0.6;
  body.colour = RandomColour(rng);
  body.stripe_colour = RandomColour(rng);
  double top = 0, bottom = 0, side = 0;
  if (box_body) {
    body.kind = Part::Kind::kBox;
    body.half = Vec3(rng.uniform(0.35, 0.7), rng.uniform(0.35, 0.7), rng.uniform(0.3, 0.6));
    for (int f = 0; f < 6; ++f)
      body.stripes[f] = rng.uniform(0.0, 1.0) < 0.3 ? rng.uniform(1, 4) : 0;
    body.stripes[4] = 0;  // the front belongs to the member
    top = body.half[1];
    bottom = -body.half[1];
    side = body.half[0];
  } else {
    body.kind = Part::Kind::kBall;
    body.half = Vec3(rng.uniform(0.45, 0.7), 0, 0);
    top = body.half[0] * 0.9;
    bottom = -body.half[0] * 0.9;
    side = body.half[0] * 0.9;
  }
  // Shared discs on the sides and the back (faces 0, 1, 5).
  const int shared_discs = rng.uniform(1, 4);
  for (int i = 0; i < shared_discs; ++i) {
    const int faces[3] = {0, 1, 5};
    AddDisc(body, faces[rng.uniform(0, 3)], rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5),
            rng.uniform(0.08, 0.2), RandomColour(rng));
  }
  std::vector<Part> extra;
  auto ball = [&](Vec3 c, double r, cv::Scalar col) {
    Part p;
    p.kind = Part::Kind::kBall;
    p.centre = c;
    p.half = Vec3(r, 0, 0);
    p.colour = col;
    extra.push_back(p);
  };
  auto box = [&](Vec3 c, Vec3 h, cv::Scalar col) {
    Part p;
    p.kind = Part::Kind::kBox;
    p.centre = c;
    p.half = h;
    p.colour = col;
    p.stripe_colour = col;
    extra.push_back(p);
  };
  if (rng.uniform(0.0, 1.0) < 0.6) {  // head, maybe with ears or horns
    const double r = rng.uniform(0.18, 0.33);
    const cv::Scalar col = rng.uniform(0.0, 1.0) < 0.5 ? body.colour : RandomColour(rng);
    const Vec3 hc(rng.uniform(-0.15, 0.15), top + r * 0.8, rng.uniform(-0.2, 0.2));
    ball(hc, r, col);
    if (rng.uniform(0.0, 1.0) < 0.6) {
      const double er = r * rng.uniform(0.3, 0.55);
      const cv::Scalar ec = RandomColour(rng);
      ball(hc + Vec3(-r * 0.7, r * 0.7, 0), er, ec);
      ball(hc + Vec3(r * 0.7, r * 0.7, 0), er, ec);
    }
  }
  if (rng.uniform(0.0, 1.0) < 0.5) {  // legs
    const int legs = rng.uniform(2, 5);
    const cv::Scalar col = RandomColour(rng);
    const double lw = rng.uniform(0.06, 0.12), lh = rng.uniform(0.12, 0.25);
    for (int i = 0; i < legs; ++i) {
      const double x = -side * 0.7 + 1.4 * side * (legs == 1 ? 0.5 : i / (legs - 1.0));
      box(Vec3(x, bottom - lh * 0.9, (i % 2 ? 0.15 : -0.15)), Vec3(lw, lh, lw), col);
    }
  }
  if (rng.uniform(0.0, 1.0) < 0.6) {  // a fin or arm on one side: asymmetric silhouette
    const double dir = rng.uniform(0.0, 1.0) < 0.5 ? 1.0 : -1.0;
    const Vec3 h(rng.uniform(0.12, 0.3), rng.uniform(0.05, 0.15), rng.uniform(0.05, 0.25));
    box(Vec3(dir * (side + h[0] * 0.9), rng.uniform(-0.2, 0.3), rng.uniform(-0.3, 0.3)), h,
        RandomColour(rng));
  }
  if (rng.uniform(0.0, 1.0) < 0.5) {  // tail at the back
    ball(Vec3(0, rng.uniform(-0.3, 0.2), -(box_body ? body.half[2] : body.half[0]) - 0.08),
         rng.uniform(0.1, 0.2), RandomColour(rng));
  }
  // The member's features, on the front only (face 4 = +z).
  cv::RNG mr(seed * 97531ULL + static_cast<uint64_t>(object) * 7919ULL + 5 + member);
  if (box_body) body.stripes[4] = mr.uniform(0, 4);
  const int own = mr.uniform(1, 4);
  for (int i = 0; i < own; ++i) {
    // Large enough to survive the 64 px crop and the noise: a member must be
    // recognisable from the front.
    const double hu = box_body ? body.half[0] : body.half[0] * 0.5;
    const double hv = box_body ? body.half[1] : body.half[0] * 0.5;
    const double r = mr.uniform(0.4, 0.65) * std::min(hu, hv);
    AddDisc(body, 4, mr.uniform(-1.0, 1.0) * (1 - r / hu), mr.uniform(-1.0, 1.0) * (1 - r / hv), r,
            RandomColour(mr));
  }
  if (mr.uniform(0.0, 1.0) < 0.5) {  // a nose
    ball(Vec3(mr.uniform(-0.15, 0.15), mr.uniform(-0.15, 0.15),
              (box_body ? body.half[2] : body.half[0]) + 0.05),
         mr.uniform(0.1, 0.18), RandomColour(mr));
  }
  toy.parts.push_back(body);
  for (auto& p : extra) toy.parts.push_back(p);
  return toy;
}

void RenderToy(const Toy& toy, double yaw, double tilt, Canvas& canvas) {
  const cv::Matx33d R = Rotation(yaw, tilt);
  // From above the camera: symmetric, so neither arm's gripper hides the lit side.
  const Vec3 light = cv::normalize(Vec3(0.0, 0.6, 0.8));
  struct Item {
    double depth;
    int part, face;  // face -1: a ball
  };
  std::vector<Item> items;
  for (int i = 0; i < static_cast<int>(toy.parts.size()); ++i) {
    const Part& p = toy.parts[i];
    if (p.kind == Part::Kind::kBall) {
      items.push_back({(R * p.centre)[2], i, -1});
      continue;
    }
    for (int f = 0; f < 6; ++f) {
      Vec3 n, c[4];
      BoxFace(p.half, f, &n, c);
      if ((R * n)[2] <= 1e-6) continue;
      items.push_back({(R * (p.centre + n.mul(p.half)))[2], i, f});
    }
  }
  std::stable_sort(items.begin(), items.end(),
                   [](const Item& a, const Item& b) { return a.depth < b.depth; });
  for (const Item& it : items) {
    const Part& p = toy.parts[it.part];
    if (it.face < 0) {
      const double r = p.half[0];
      const Vec3 c = R * p.centre;
      const int rad = static_cast<int>(std::lround(16 * canvas.scale * r));
      cv::circle(canvas.bgr, canvas.Px(c), rad, Shade(p.colour, 0.55), -1, cv::LINE_AA, 4);
      cv::circle(canvas.mask, canvas.Px(c), rad, cv::Scalar(255), -1, cv::LINE_8, 4);
      // Lit side: the light comes from above the camera.
      cv::circle(canvas.bgr, canvas.Px(c + Vec3(0.0, 0.25 * r, 0)), rad * 7 / 10,
                 Shade(p.colour, 0.8), -1, cv::LINE_AA, 4);
      cv::circle(canvas.bgr, canvas.Px(c + Vec3(0.0, 0.45 * r, 0)), rad / 4, Shade(p.colour, 1.15),
                 -1, cv::LINE_AA, 4);
      for (const Disc& d : p.discs[0]) DrawDisc(canvas, R, p.centre, d);
      continue;
    }
    Vec3 n, c[4];
    BoxFace(p.half, it.face, &n, c);
    const Vec3 rn = R * n;
    const double k = 0.35 + 0.75 * std::max(0.0, rn.dot(light));
    cv::Point pts[4];
    Vec3 w[4];
    for (int j = 0; j < 4; ++j) {
      w[j] = R * (p.centre + c[j]);
      pts[j] = canvas.Px(w[j]);
    }
    cv::fillConvexPoly(canvas.bgr, pts, 4, Shade(p.colour, k), cv::LINE_AA, 4);
    cv::fillConvexPoly(canvas.mask, pts, 4, cv::Scalar(255), cv::LINE_8, 4);
    const int stripes = p.stripes[it.face];
    const int thick = std::max(1, static_cast<int>(std::lround(canvas.scale * 0.05)));
    for (int s = 1; s <= stripes; ++s) {
      const double t = s / (stripes + 1.0);
      const Vec3 a = w[0] + (w[1] - w[0]) * t, b = w[3] + (w[2] - w[3]) * t;
      cv::line(canvas.bgr, canvas.Px(a), canvas.Px(b), Shade(p.stripe_colour, k), thick,
               cv::LINE_AA, 4);
    }
    for (const Disc& d : p.discs[it.face]) DrawDisc(canvas, R, p.centre, d);
  }
}

}  // namespace rubi::aor::learn::procedural_internal
