// Track dataset reading: structure first, then (optionally) every image.
#include "models/aor_learn/dataset.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>

#include "absl/strings/str_cat.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace rubi::aor::learn {
namespace {

using nlohmann::json;

// Far above any image side, and small enough that x + width and width * height fit in int.
constexpr double kMaxBoxPixels = 1 << 15;

absl::Status Bad(const std::filesystem::path& file, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(file.string(), ": ", what));
}

}  // namespace

size_t ImageTrack::NearestFrame(double angle) const {
  size_t best = 0;
  for (size_t i = 1; i < frames.size(); ++i) {
    if (std::abs(frames[i].angle - angle) < std::abs(frames[best].angle - angle)) best = i;
  }
  return best;
}

absl::StatusOr<TrackDataset> ReadTrackDataset(const std::filesystem::path& dir, bool check_images) {
  const std::filesystem::path file = dir / "tracks.json";
  std::ifstream in(file);
  if (!in) return absl::NotFoundError(absl::StrCat(file.string(), ": cannot open (missing?)"));
  json j;
  try {
    j = json::parse(in);
  } catch (const std::exception& e) {
    return absl::DataLossError(absl::StrCat(file.string(), ": not valid JSON: ", e.what()));
  }
  TrackDataset ds;
  ds.dir = dir;
  try {
    if (!j.contains("labels") || !j["labels"].is_array() || j["labels"].empty()) {
      return Bad(file, "'labels' must be a non-empty array of names");
    }
    std::set<std::string> seen;
    for (const auto& l : j["labels"]) {
      const std::string name = l.get<std::string>();
      if (name.empty() || !seen.insert(name).second) {
        return Bad(file, absl::StrCat("label '", name, "' is empty or repeated"));
      }
      ds.labels.push_back(name);
    }
    if (j.contains("arm_range")) {
      for (int a = 0; a < kNumArms; ++a) {
        const char* arm = ArmName(static_cast<Arm>(a));
        if (!j["arm_range"].contains(arm)) continue;
        const auto& r = j["arm_range"][arm];
        ds.arm_range[a] = AngleRange{r.at(0).get<double>(), r.at(1).get<double>()};
        if (!(ds.arm_range[a].min_angle < ds.arm_range[a].max_angle)) {
          return Bad(file, absl::StrCat("arm_range.", arm, " is not an increasing pair"));
        }
      }
    }
    if (!j.contains("tracks") || !j["tracks"].is_array() || j["tracks"].empty()) {
      return Bad(file, "'tracks' must be a non-empty array");
    }
    std::set<std::string> ids;
    for (const auto& t : j["tracks"]) {
      ImageTrack tr;
      tr.id = t.at("id").get<std::string>();
      if (!ids.insert(tr.id).second)
        return Bad(file, absl::StrCat("track id '", tr.id, "' repeated"));
      const std::string where = absl::StrCat("track '", tr.id, "'");
      const std::string label = t.at("label").get<std::string>();
      auto it = std::find(ds.labels.begin(), ds.labels.end(), label);
      if (it == ds.labels.end()) {
        return Bad(file, absl::StrCat(where, ": label '", label, "' is not in 'labels'"));
      }
      tr.label = static_cast<int>(it - ds.labels.begin());
      const std::string arm = t.at("arm").get<std::string>();
      if (arm == "left") {
        tr.arm = Arm::kLeft;
      } else if (arm == "right") {
        tr.arm = Arm::kRight;
      } else {
        return Bad(file, absl::StrCat(where, ": arm '", arm, "' is not left or right"));
      }
      const std::string split = t.at("split").get<std::string>();
      if (split == "train") {
        tr.split = Split::kTrain;
      } else if (split == "test") {
        tr.split = Split::kTest;
      } else {
        return Bad(file, absl::StrCat(where, ": split '", split, "' is not train or test"));
      }
      const auto& frames = t.at("frames");
      if (!frames.is_array() || frames.empty()) return Bad(file, absl::StrCat(where, " is empty"));
      if (frames.size() == 1) {
        return Bad(file, absl::StrCat(where, " has one frame; actions need at least two"));
      }
      const AngleRange& range = ds.arm_range[static_cast<int>(tr.arm)];
      for (size_t i = 0; i < frames.size(); ++i) {
        const auto& f = frames[i];
        ImageFrame fr;
        fr.image = f.at("image").get<std::string>();
        fr.angle = f.at("angle").get<double>();
        if (!std::isfinite(fr.angle) || !range.Contains(fr.angle, 1e-6)) {
          return Bad(
              file, absl::StrCat(where, " frame ", i, ": angle ", fr.angle, " is outside the ", arm,
                                 " arm's range [", range.min_angle, ", ", range.max_angle, "]"));
        }
        if (f.contains("bbox")) {
          // Range-checked as doubles first: get<int>() of a larger number is undefined, and
          // x + width or width * height of int-sized values overflows later.
          const auto& b = f["bbox"];
          double v[4];
          for (int k = 0; k < 4; ++k) v[k] = b.at(k).get<double>();
          if (!(v[2] > 0 && v[3] > 0)) {
            return Bad(file, absl::StrCat(where, " frame ", i, ": bbox has no area"));
          }
          for (int k = 0; k < 4; ++k) {
            if (!(std::abs(v[k]) <= kMaxBoxPixels)) {
              return Bad(file, absl::StrCat(where, " frame ", i, ": bbox value ", v[k],
                                            " is beyond +-", kMaxBoxPixels, " pixels"));
            }
          }
          fr.bbox = cv::Rect(static_cast<int>(v[0]), static_cast<int>(v[1]), static_cast<int>(v[2]),
                             static_cast<int>(v[3]));
          if (fr.bbox->width <= 0 || fr.bbox->height <= 0) {
            return Bad(file, absl::StrCat(where, " frame ", i, ": bbox has no area"));
          }
        }
        tr.frames.push_back(std::move(fr));
      }
      std::stable_sort(tr.frames.begin(), tr.frames.end(),
                       [](const ImageFrame& a, const ImageFrame& b) { return a.angle < b.angle; });
      ds.tracks.push_back(std::move(tr));
    }
  } catch (const std::exception& e) {
    return Bad(file, absl::StrCat("malformed: ", e.what()));
  }
  std::set<int> train_labels;
  bool any_test = false;
  for (const auto& t : ds.tracks) {
    if (t.split == Split::kTrain) train_labels.insert(t.label);
    any_test |= t.split == Split::kTest;
  }
  if (train_labels.empty()) return Bad(file, "no training tracks");
  if (!any_test) return Bad(file, "no test tracks");
  for (const auto& t : ds.tracks) {
    if (t.split == Split::kTest && !train_labels.count(t.label)) {
      return Bad(file, absl::StrCat("test track '", t.id, "' has label '", ds.labels[t.label],
                                    "' which no training track has"));
    }
  }
  if (check_images) {
    for (const auto& t : ds.tracks) {
      for (const auto& f : t.frames) {
        absl::StatusOr<cv::Mat> img = LoadFrameImage(ds, f);
        if (!img.ok()) {
          return absl::Status(img.status().code(),
                              absl::StrCat("track '", t.id, "': ", img.status().message()));
        }
        if (f.bbox && (f.bbox->x < 0 || f.bbox->y < 0 || f.bbox->br().x > img->cols ||
                       f.bbox->br().y > img->rows)) {
          return Bad(ds.ImagePath(f), absl::StrCat("bbox of track '", t.id, "' lies outside the ",
                                                   img->cols, "x", img->rows, " image"));
        }
      }
    }
  }
  return ds;
}

absl::StatusOr<cv::Mat> LoadFrameImage(const TrackDataset& dataset, const ImageFrame& frame) {
  const std::filesystem::path p = dataset.ImagePath(frame);
  std::error_code ec;
  if (!std::filesystem::is_regular_file(p, ec)) {
    return absl::NotFoundError(absl::StrCat(p.string(), ": image file missing"));
  }
  cv::Mat img;
  try {
    img = cv::imread(p.string(), cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    return absl::DataLossError(absl::StrCat(p.string(), ": cannot decode image: ", e.what()));
  }
  if (img.empty()) {
    return absl::DataLossError(absl::StrCat(p.string(), ": corrupt or unsupported image"));
  }
  return img;
}

absl::Status WriteTrackDataset(const TrackDataset& ds) {
  json j;
  j["labels"] = ds.labels;
  for (int a = 0; a < kNumArms; ++a) {
    j["arm_range"][ArmName(static_cast<Arm>(a))] = {ds.arm_range[a].min_angle,
                                                    ds.arm_range[a].max_angle};
  }
  j["tracks"] = json::array();
  for (const auto& t : ds.tracks) {
    json jt;
    jt["id"] = t.id;
    jt["label"] = ds.labels[t.label];
    jt["arm"] = ArmName(t.arm);
    jt["split"] = t.split == Split::kTrain ? "train" : "test";
    jt["frames"] = json::array();
    for (const auto& f : t.frames) {
      json jf{{"image", f.image}, {"angle", f.angle}};
      if (f.bbox) jf["bbox"] = {f.bbox->x, f.bbox->y, f.bbox->width, f.bbox->height};
      jt["frames"].push_back(jf);
    }
    j["tracks"].push_back(jt);
  }
  const std::filesystem::path file = ds.dir / "tracks.json";
  const std::filesystem::path tmp = ds.dir / "tracks.json.tmp";
  {
    std::ofstream out(tmp);
    if (!out) return absl::InternalError(absl::StrCat(tmp.string(), ": cannot write"));
    out << j.dump(1);
    if (!out) return absl::InternalError(absl::StrCat(tmp.string(), ": write failed"));
  }
  std::error_code ec;
  std::filesystem::rename(tmp, file, ec);
  if (ec)
    return absl::InternalError(absl::StrCat(file.string(), ": rename failed: ", ec.message()));
  return absl::OkStatus();
}

ImageTrack NewGraspTrack(const std::string& name, int label, Arm arm, Split split, int grasp) {
  ImageTrack tr;
  tr.id = absl::StrCat(name, arm == Arm::kLeft ? "_L" : "_R",
                       split == Split::kTrain ? "_train" : "_test", grasp);
  tr.label = label;
  tr.arm = arm;
  tr.split = split;
  return tr;
}

void ScatterShapes(cv::Mat& m, int count, int rect_min, int rect_div, int ellipse_div,
                   cv::RNG& rng) {
  const int size = m.cols;
  for (int i = 0; i < count; ++i) {
    const cv::Scalar c(rng.uniform(0, 255), rng.uniform(0, 255), rng.uniform(0, 255));
    const cv::Point p(rng.uniform(0, size), rng.uniform(0, size));
    if (i % 2) {
      cv::rectangle(m, p,
                    p + cv::Point(rng.uniform(rect_min, size / rect_div),
                                  rng.uniform(rect_min, size / rect_div)),
                    c, -1);
    } else {
      cv::ellipse(m, p,
                  cv::Size(rng.uniform(3, size / ellipse_div), rng.uniform(3, size / ellipse_div)),
                  rng.uniform(0, 180), 0, 360, c, -1);
    }
  }
}

absl::Status AppendNoisyFrame(cv::Mat frame, double noise_sigma, cv::RNG& rng,
                              const std::filesystem::path& dir, int k, double angle,
                              const cv::Rect& box, ImageTrack& track) {
  cv::Mat noise(frame.size(), CV_16SC3);
  rng.fill(noise, cv::RNG::NORMAL, 0, noise_sigma);
  cv::Mat f16;
  frame.convertTo(f16, CV_16SC3);
  f16 += noise;
  f16.convertTo(frame, CV_8UC3);
  ImageFrame fr;
  fr.image = absl::StrCat("img/", track.id, "_", k, ".png");
  fr.angle = angle;
  fr.bbox = box;
  static const std::vector<int> kPngParams = {cv::IMWRITE_PNG_COMPRESSION, 1};
  if (!cv::imwrite((dir / fr.image).string(), frame, kPngParams)) {
    return absl::InternalError(absl::StrCat((dir / fr.image).string(), ": cannot write image"));
  }
  track.frames.push_back(std::move(fr));
  return absl::OkStatus();
}

}  // namespace rubi::aor::learn
