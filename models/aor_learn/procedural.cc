// Procedural toy objects rendered with OpenCV, and the GERMS-like dataset
// built from them.
#include "models/aor_learn/procedural.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "models/aor_learn/procedural_toy.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace rubi::aor::learn {
namespace {

using procedural_internal::Canvas;
using procedural_internal::MakeToy;
using procedural_internal::RenderToy;
using procedural_internal::Toy;

// Disjoint photo pools so that test grasps show clutter no training grasp has.
const char* const kTrainPhotos[] = {"baboon.jpg", "building.jpg", "fruits.jpg",  "home.jpg",
                                    "board.jpg",  "stuff.jpg",    "leuvenA.jpg", "aero1.jpg"};
const char* const kTestPhotos[] = {"aero3.jpg",   "butterfly.jpg",    "messi5.jpg",
                                   "leuvenB.jpg", "squirrel_cls.jpg", "orange.jpg"};

constexpr int kSceneFrames = 4;  // frames per background scene

std::filesystem::path PhotoDir(const ProceduralOptions& o) {
  return o.photo_dir.empty() ? std::filesystem::path("/usr/share/doc/opencv-doc/examples/data")
                             : o.photo_dir;
}

std::vector<cv::Mat> LoadPhotos(const ProceduralOptions& o, bool test) {
  std::vector<cv::Mat> out;
  const auto& names =
      test ? std::vector<const char*>(std::begin(kTestPhotos), std::end(kTestPhotos))
           : std::vector<const char*>(std::begin(kTrainPhotos), std::end(kTrainPhotos));
  for (const char* name : names) {
    if (!std::filesystem::exists(PhotoDir(o) / name)) continue;
    cv::Mat m = cv::imread((PhotoDir(o) / name).string(), cv::IMREAD_COLOR);
    if (!m.empty() && m.cols >= o.image_size * 2 && m.rows >= o.image_size * 2) out.push_back(m);
  }
  return out;
}

// Clutter without photos: smooth colour noise plus random shapes.
cv::Mat NoiseClutter(int size, cv::RNG& rng) {
  cv::Mat small(6, 6, CV_8UC3), m;
  rng.fill(small, cv::RNG::UNIFORM, 20, 235);
  cv::resize(small, m, cv::Size(size, size), 0, 0, cv::INTER_CUBIC);
  ScatterShapes(m, 14, 4, 3, 4, rng);
  return m;
}

double OccluderShare(const ProceduralOptions& o, double angle) {
  const double u = std::abs(angle / std::numbers::pi - 0.5) * 2.0;  // 0 mid, 1 at the ends
  return o.occluder_min + (o.occluder_max - o.occluder_min) * u * u;
}

}  // namespace

absl::Status ValidateProceduralOptions(const ProceduralOptions& o) {
  auto range = [](const char* name, double v, double lo, double hi) -> absl::Status {
    if (!(v >= lo && v <= hi)) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, " = ", v, " must be in [", lo, ", ", hi, "]"));
    }
    return absl::OkStatus();
  };
  for (absl::Status st :
       {range("objects", o.num_objects, 2, 200), range("family_size", o.family_size, 1, 8),
        range("train_grasps", o.train_grasps, 1, 20), range("test_grasps", o.test_grasps, 1, 20),
        range("frames", o.frames, 2, 400), range("image_size", o.image_size, 32, 512),
        range("noise_sigma", o.noise_sigma, 0, 100), range("max_tilt", o.max_tilt, 0, 1.2),
        range("frame_wobble", o.frame_wobble, 0, 0.5),
        range("occluder_min", o.occluder_min, 0, 0.9),
        range("occluder_max", o.occluder_max, o.occluder_min, 0.9)}) {
    if (!st.ok()) return st;
  }
  if (o.out_dir.empty()) return absl::InvalidArgumentError("out_dir is empty");
  return absl::OkStatus();
}

ProceduralView RenderProceduralObject(uint64_t seed, int object, int family_size, double yaw,
                                      double tilt, int size) {
  const Toy toy = MakeToy(seed, object, std::max(1, family_size));
  Canvas c{cv::Mat(size, size, CV_8UC3, cv::Scalar::all(0)),
           cv::Mat(size, size, CV_8UC1, cv::Scalar(0)), cv::Point2d(size / 2.0, size / 2.0),
           size * 0.3};
  RenderToy(toy, yaw, tilt, c);
  return {c.bgr, c.mask};
}

std::vector<std::filesystem::path> ProceduralPhotos(const ProceduralOptions& o) {
  std::vector<std::filesystem::path> out;
  for (bool test : {false, true}) {
    for (const char* n :
         test ? std::vector<const char*>(std::begin(kTestPhotos), std::end(kTestPhotos))
              : std::vector<const char*>(std::begin(kTrainPhotos), std::end(kTrainPhotos))) {
      if (std::filesystem::exists(PhotoDir(o) / n)) out.push_back(PhotoDir(o) / n);
    }
  }
  return out;
}

absl::StatusOr<TrackDataset> BuildProceduralDataset(
    const ProceduralOptions& o, const std::function<void(const std::string&)>& progress) {
  absl::Status st = ValidateProceduralOptions(o);
  if (!st.ok()) return st;
  const std::vector<cv::Mat> photos[2] = {LoadPhotos(o, false), LoadPhotos(o, true)};
  std::error_code ec;
  std::filesystem::create_directories(o.out_dir / "img", ec);
  if (ec) return absl::InternalError(absl::StrCat(o.out_dir.string(), ": ", ec.message()));
  TrackDataset ds;
  ds.dir = o.out_dir;
  for (int i = 0; i < o.num_objects; ++i) ds.labels.push_back(absl::StrFormat("toy%02d", i + 1));
  const int S = o.image_size;
  const auto start = std::chrono::steady_clock::now();
  int track_index = 0;
  for (int obj = 0; obj < o.num_objects; ++obj) {
    const Toy toy = MakeToy(o.seed, obj, o.family_size);
    for (int arm = 0; arm < kNumArms; ++arm) {
      for (int split = 0; split < 2; ++split) {
        const int grasps = split == 0 ? o.train_grasps : o.test_grasps;
        for (int g = 0; g < grasps; ++g, ++track_index) {
          cv::RNG rng(o.seed * 1000003ULL + static_cast<uint64_t>(track_index) * 7919ULL + 29);
          ImageTrack tr = NewGraspTrack(ds.labels[obj], obj, static_cast<Arm>(arm),
                                        split == 0 ? Split::kTrain : Split::kTest, g);
          // How the object sits in the gripper, for this grasp.
          const double yaw0 = rng.uniform(0.0, 2 * std::numbers::pi);
          const double tilt = rng.uniform(-o.max_tilt, o.max_tilt);
          const double scale = S * 0.32 * rng.uniform(0.88, 1.12);
          const double cx = S / 2.0 + rng.uniform(-S / 14.0, S / 14.0);
          const double cy = S / 2.0 + rng.uniform(-S / 14.0, S / 14.0);
          const double gain = rng.uniform(0.9, 1.1), offset = rng.uniform(-12.0, 12.0);
          // The background is a TV showing classroom scenes, as in GERMS: each
          // scene pans across a photo and cuts to another every few frames, so a
          // track's views do not share one backdrop (errors that a backdrop
          // causes are not repeated in every view) and no backdrop is tied to
          // one object.
          cv::Mat src;
          int side = S;
          cv::Point2d from, to;
          const auto& pool = photos[split];
          auto new_scene = [&] {
            if (!pool.empty()) {
              src = pool[rng.uniform(0, static_cast<int>(pool.size()))];
              side = rng.uniform(S, std::max(S + 1, std::min(src.cols, src.rows) / 2));
            } else {
              src = NoiseClutter(2 * S, rng);
            }
            from = cv::Point2d(rng.uniform(0, src.cols - side + 1),
                               rng.uniform(0, src.rows - side + 1));
            to = cv::Point2d(rng.uniform(0, src.cols - side + 1),
                             rng.uniform(0, src.rows - side + 1));
          };
          for (int k = 0; k < o.frames; ++k) {
            const double angle = k * std::numbers::pi / (o.frames - 1);
            Canvas c{cv::Mat(S, S, CV_8UC3, cv::Scalar::all(0)),
                     cv::Mat(S, S, CV_8UC1, cv::Scalar(0)),
                     cv::Point2d(cx + rng.uniform(-1.5, 1.5), cy + rng.uniform(-1.5, 1.5)), scale};
            // Per-frame wobble of the hand and flicker of the light: nuisances that
            // change from view to view, so fusing views averages them out.
            // The wrists are mirror images: the left one turns the object the other way.
            RenderToy(toy, yaw0 + (arm == 0 ? -angle : angle) + rng.uniform(-0.05, 0.05),
                      tilt + rng.uniform(-o.frame_wobble, o.frame_wobble), c);
            cv::Mat obj_img;
            c.bgr.convertTo(obj_img, CV_8UC3, gain, offset + rng.uniform(-12.0, 12.0));
            if (k % kSceneFrames == 0) new_scene();
            const cv::Point2d at = from + (to - from) * ((k % kSceneFrames) / (kSceneFrames - 1.0));
            cv::Mat frame;
            cv::resize(src(cv::Rect(static_cast<int>(at.x), static_cast<int>(at.y), side, side)),
                       frame, cv::Size(S, S), 0, 0, cv::INTER_AREA);
            obj_img.copyTo(frame, c.mask);
            cv::Rect box = cv::boundingRect(c.mask) & cv::Rect(0, 0, S, S);
            if (box.width < 4 || box.height < 4) box = cv::Rect(0, 0, S, S);
            // Gripper from the arm's side; its reach depends on the wrist angle only.
            const int bar = static_cast<int>(std::lround(OccluderShare(o, angle) * box.width));
            const cv::Scalar metal(72, 76, 82), edge(40, 42, 45);
            const int y0 = box.y + box.height * 3 / 10, h = std::max(2, box.height * 2 / 5);
            const int jaw = std::max(2, box.width / 12);
            if (arm == 0) {
              const int x1 = box.x + bar;
              cv::rectangle(frame, cv::Rect(0, y0, std::max(1, x1), h), metal, -1);
              cv::rectangle(frame, cv::Rect(std::max(0, x1 - jaw), box.y, jaw, box.height), edge,
                            -1);
            } else {
              const int x0 = box.br().x - bar;
              cv::rectangle(frame, cv::Rect(x0, y0, std::max(1, S - x0), h), metal, -1);
              cv::rectangle(frame, cv::Rect(x0, box.y, jaw, box.height), edge, -1);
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
    if (progress && ((obj + 1) % std::max(1, o.num_objects / 5) == 0 || obj + 1 == o.num_objects)) {
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const double done = (obj + 1.0) / o.num_objects;
      progress(absl::StrFormat("procedural: %d/%d objects, elapsed %.1fs ETA %.1fs", obj + 1,
                               o.num_objects, el, el * (1 - done) / done));
    }
  }
  st = WriteTrackDataset(ds);
  if (!st.ok()) return st;
  return ds;
}

}  // namespace rubi::aor::learn
