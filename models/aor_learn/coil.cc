// COIL-20 benchmark generator.
#include "models/aor_learn/coil.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace rubi::aor::learn {
namespace {

constexpr int kViewsPerHalf = 36;
const char* const kTrainPhotos[] = {"baboon.jpg", "building.jpg", "fruits.jpg",  "home.jpg",
                                    "board.jpg",  "stuff.jpg",    "leuvenA.jpg", "aero1.jpg"};
const char* const kTestPhotos[] = {"aero3.jpg",   "butterfly.jpg",    "messi5.jpg",
                                   "leuvenB.jpg", "squirrel_cls.jpg", "orange.jpg"};

std::filesystem::path PhotoDir(const CoilOptions& o) {
  return o.photo_dir.empty() ? std::filesystem::path("/usr/share/doc/opencv-doc/examples/data")
                             : o.photo_dir;
}

std::vector<cv::Mat> LoadPhotos(const CoilOptions& o, bool test) {
  std::vector<cv::Mat> out;
  for (const char* name :
       test ? std::vector<const char*>(std::begin(kTestPhotos), std::end(kTestPhotos))
            : std::vector<const char*>(std::begin(kTrainPhotos), std::end(kTrainPhotos))) {
    cv::Mat m = cv::imread((PhotoDir(o) / name).string(), cv::IMREAD_COLOR);
    if (!m.empty() && m.cols >= o.image_size * 2 && m.rows >= o.image_size * 2) out.push_back(m);
  }
  return out;
}

// Clutter when no photos are installed: random rectangles and ellipses.
cv::Mat ProceduralClutter(int size, cv::RNG& rng) {
  cv::Mat m(size, size, CV_8UC3, cv::Scalar::all(rng.uniform(40, 200)));
  ScatterShapes(m, 25, 5, 2, 3, rng);
  return m;
}

}  // namespace

CoilSweep DrawCoilSweep(const CoilOptions& o, Split split, cv::RNG& rng) {
  const int test = split == Split::kTest ? 1 : 0;
  if (o.split == CoilSplit::kAngularRange) return CoilSweep{test * kViewsPerHalf, 1, kViewsPerHalf};
  return CoilSweep{2 * rng.uniform(0, kViewsPerHalf) + test, 2, kViewsPerHalf / 2};
}

double OccluderFraction(const CoilOptions& o, double angle) {
  const double u = std::abs(angle / std::numbers::pi - 0.5) * 2.0;  // 0 mid, 1 at the ends
  return o.occluder_min + (o.occluder_max - o.occluder_min) * u * u;
}

std::vector<std::filesystem::path> ClutterPhotos(const CoilOptions& o) {
  std::vector<std::filesystem::path> out;
  for (const char* n : kTrainPhotos) {
    if (std::filesystem::exists(PhotoDir(o) / n)) out.push_back(PhotoDir(o) / n);
  }
  for (const char* n : kTestPhotos) {
    if (std::filesystem::exists(PhotoDir(o) / n)) out.push_back(PhotoDir(o) / n);
  }
  return out;
}

absl::StatusOr<TrackDataset> BuildCoilDataset(const CoilOptions& o) {
  if (o.num_objects < 2 || o.num_objects > 20) {
    return absl::InvalidArgumentError(
        absl::StrCat("num_objects = ", o.num_objects, " must be in 2..20 (COIL-20)"));
  }
  if (o.train_grasps < 1 || o.test_grasps < 1) {
    return absl::InvalidArgumentError("train_grasps and test_grasps must be >= 1");
  }
  // Load every source view first so a missing file fails before any writing.
  std::vector<std::vector<cv::Mat>> views(o.num_objects);
  for (int obj = 0; obj < o.num_objects; ++obj) {
    for (int v = 0; v < 2 * kViewsPerHalf; ++v) {
      const auto p = o.coil_dir / absl::StrCat("obj", obj + 1, "__", v, ".png");
      cv::Mat m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
      if (m.empty()) return absl::NotFoundError(absl::StrCat(p.string(), ": missing or corrupt"));
      views[obj].push_back(m);
    }
  }
  const std::vector<cv::Mat> photos[2] = {LoadPhotos(o, false), LoadPhotos(o, true)};
  std::error_code ec;
  std::filesystem::create_directories(o.out_dir / "img", ec);
  if (ec) return absl::InternalError(absl::StrCat(o.out_dir.string(), ": ", ec.message()));

  TrackDataset ds;
  ds.dir = o.out_dir;
  for (int obj = 0; obj < o.num_objects; ++obj) ds.labels.push_back(absl::StrCat("obj", obj + 1));
  const int S = o.image_size;
  int track_index = 0;
  for (int obj = 0; obj < o.num_objects; ++obj) {
    for (int arm = 0; arm < kNumArms; ++arm) {
      for (int split = 0; split < 2; ++split) {
        const int grasps = split == 0 ? o.train_grasps : o.test_grasps;
        for (int g = 0; g < grasps; ++g, ++track_index) {
          cv::RNG rng(o.seed * 1000003ULL + static_cast<uint64_t>(track_index) * 7919ULL + 17);
          ImageTrack tr = NewGraspTrack(ds.labels[obj], obj, static_cast<Arm>(arm),
                                        split == 0 ? Split::kTrain : Split::kTest, g);
          const CoilSweep sweep = DrawCoilSweep(o, split == 0 ? Split::kTrain : Split::kTest, rng);
          // Per-grasp nuisances.
          const double scale = o.object_scale * rng.uniform(0.92, 1.08);
          const int obj_px = std::max(16, static_cast<int>(std::lround(S * scale)));
          const int cx = S / 2 + rng.uniform(-S / 12, S / 12 + 1);
          const int cy = S / 2 + rng.uniform(-S / 12, S / 12 + 1);
          const double gain = rng.uniform(0.75, 1.2);
          const double offset = rng.uniform(-25.0, 25.0);
          cv::Mat bg;
          const auto& pool = photos[split];
          if (!pool.empty()) {
            const cv::Mat& ph = pool[rng.uniform(0, static_cast<int>(pool.size()))];
            const int w = std::min(ph.cols, ph.rows) / 2;
            const int side = rng.uniform(S, std::max(S + 1, w));
            const cv::Rect r(rng.uniform(0, ph.cols - side + 1), rng.uniform(0, ph.rows - side + 1),
                             side, side);
            cv::resize(ph(r), bg, cv::Size(S, S), 0, 0, cv::INTER_AREA);
          } else {
            bg = ProceduralClutter(S, rng);
          }
          for (int k = 0; k < sweep.frames; ++k) {
            const double angle = k * std::numbers::pi / (sweep.frames - 1);
            const cv::Mat& src =
                views[obj][(sweep.first_view + sweep.step * k) % (2 * kViewsPerHalf)];
            cv::Mat obj_img, mask;
            cv::resize(src, obj_img, cv::Size(obj_px, obj_px), 0, 0, cv::INTER_AREA);
            cv::threshold(obj_img, mask, 12, 255, cv::THRESH_BINARY);
            cv::Mat adj;
            obj_img.convertTo(adj, CV_8U, gain, offset);
            cv::Mat obj_bgr;
            cv::cvtColor(adj, obj_bgr, cv::COLOR_GRAY2BGR);
            cv::Mat frame = bg.clone();
            const int jx = rng.uniform(-2, 3), jy = rng.uniform(-2, 3);
            cv::Rect box(cx - obj_px / 2 + jx, cy - obj_px / 2 + jy, obj_px, obj_px);
            box &= cv::Rect(0, 0, S, S);
            const cv::Rect src_box(box.x - (cx - obj_px / 2 + jx), box.y - (cy - obj_px / 2 + jy),
                                   box.width, box.height);
            obj_bgr(src_box).copyTo(frame(box), mask(src_box));
            // Gripper: identical for every grasp at a given angle.
            const int bar = static_cast<int>(std::lround(OccluderFraction(o, angle) * box.width));
            const cv::Scalar metal(70, 75, 80);
            if (arm == 0) {
              cv::rectangle(frame, cv::Rect(0, box.y, box.x + bar, box.height), metal, -1);
            } else {
              cv::rectangle(frame,
                            cv::Rect(box.br().x - bar, box.y, S - box.br().x + bar, box.height),
                            metal, -1);
              cv::rectangle(frame,
                            cv::Rect(box.x + box.width / 3, 0, box.width / 6, box.y + bar / 2),
                            metal, -1);
            }
            if (absl::Status st =
                    AppendNoisyFrame(frame, o.noise_sigma, rng, o.out_dir, k, angle, box, tr);
                !st.ok()) {
              return st;
            }
          }
          ds.tracks.push_back(std::move(tr));
        }
      }
    }
  }
  absl::Status st = WriteTrackDataset(ds);
  if (!st.ok()) return st;
  return ds;
}

}  // namespace rubi::aor::learn
