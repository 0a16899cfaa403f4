#include "client/rubictl_faces.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"

namespace rubi::client {
namespace fs = std::filesystem;

namespace {

bool IsImageFile(const fs::path& p) {
  static const char* kExts[] = {".jpg", ".jpeg", ".png", ".pgm",  ".ppm",
                                ".pnm", ".bmp",  ".tif", ".tiff", ".webp"};
  std::string ext = absl::AsciiStrToLower(p.extension().string());
  return std::any_of(std::begin(kExts), std::end(kExts), [&](const char* e) { return ext == e; });
}

absl::StatusOr<v1::Role> ParseRole(const std::string& role) {
  if (role == "toddler") return v1::ROLE_TODDLER;
  if (role == "adult") return v1::ROLE_ADULT;
  if (role == "teacher") return v1::ROLE_TEACHER;
  return absl::InvalidArgumentError(
      absl::StrFormat("--role %s is not one of toddler, adult, teacher", role));
}

}  // namespace

absl::StatusOr<v1::Image> LoadImageFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrFormat("cannot read %s", path));
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  v1::Image image;
  const bool jpeg = bytes.size() >= 3 && bytes.compare(0, 3, "\xFF\xD8\xFF") == 0;
  const bool png = bytes.size() >= 8 && bytes.compare(0, 8, "\x89PNG\r\n\x1A\n") == 0;
  if (jpeg || png) {
    image.set_encoded(std::move(bytes));
    return image;
  }
  cv::Mat m = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (m.empty() || m.depth() != CV_8U) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s is neither JPEG/PNG nor an 8-bit image OpenCV can read", path));
  }
  v1::RawImage* raw = image.mutable_raw();
  raw->set_width(static_cast<uint32_t>(m.cols));
  raw->set_height(static_cast<uint32_t>(m.rows));
  switch (m.channels()) {
    case 1:
      raw->set_format(v1::PIXEL_FORMAT_GRAY8);
      break;
    case 3:
      raw->set_format(v1::PIXEL_FORMAT_BGR8);
      break;
    case 4:
      raw->set_format(v1::PIXEL_FORMAT_BGRA8);
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrFormat("%s has %d channels (1, 3 or 4 expected)", path, m.channels()));
  }
  if (!m.isContinuous()) m = m.clone();
  raw->set_pixels(std::string(reinterpret_cast<const char*>(m.data), m.total() * m.elemSize()));
  return image;
}

int CmdEnroll(RubiClient& client, const std::string& classroom, const std::string& folder,
              const std::string& role_name, bool crops) {
  auto role = ParseRole(role_name);
  if (!role.ok()) {
    std::fprintf(stderr, "rubictl: %s\n", std::string(role.status().message()).c_str());
    return 2;
  }
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) {
    std::fprintf(stderr, "rubictl: --folder %s is not a directory\n", folder.c_str());
    return 2;
  }
  std::vector<fs::path> people;
  for (const auto& e : fs::directory_iterator(folder)) {
    if (e.is_directory()) people.push_back(e.path());
  }
  std::sort(people.begin(), people.end());
  if (people.empty()) {
    std::fprintf(stderr, "rubictl: %s has no sub-folders (one per person expected)\n",
                 folder.c_str());
    return 2;
  }
  int failures = 0;
  for (const fs::path& dir : people) {
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir)) {
      if (e.is_regular_file() && IsImageFile(e.path())) files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
    const std::string name = dir.filename().string();
    if (files.empty()) {
      std::fprintf(stderr, "%s: no image files, skipped\n", name.c_str());
      ++failures;
      continue;
    }
    v1::EnrollPersonRequest req;
    req.set_classroom_id(classroom);
    req.set_name(name);
    req.set_role(*role);
    bool load_failed = false;
    for (const fs::path& f : files) {
      auto img = LoadImageFile(f.string());
      if (!img.ok()) {
        std::fprintf(stderr, "%s: %s\n", name.c_str(), std::string(img.status().message()).c_str());
        load_failed = true;
        break;
      }
      v1::EnrollmentImage* ei = req.add_images();
      *ei->mutable_image() = *std::move(img);
      ei->set_is_face_crop(crops);
    }
    if (load_failed) {
      ++failures;
      continue;
    }
    auto person = client.EnrollPerson(req);
    if (!person.ok()) {
      // images[i] in the daemon's message is the i-th file in sorted order.
      std::fprintf(stderr, "%s: %s: %s (images are in file-name order: %s ...)\n", name.c_str(),
                   absl::StatusCodeToString(person.status().code()).c_str(),
                   std::string(person.status().message()).c_str(),
                   files.front().filename().string().c_str());
      ++failures;
      continue;
    }
    std::printf("enrolled %s as %s in %s (%u images)\n", name.c_str(), person->person_id().c_str(),
                classroom.c_str(), person->num_images());
  }
  std::printf("%zu enrolled, %d failed\n", people.size() - failures, failures);
  return failures == 0 ? 0 : 1;
}

int CmdAnalyze(RubiClient& client, const std::string& classroom,
               const std::vector<std::string>& images) {
  std::map<std::string, std::string> names;
  if (auto list = client.ListPeople(classroom); list.ok()) {
    for (const auto& p : list->people()) names[p.person_id()] = p.name();
  }
  int failures = 0;
  uint64_t sequence = 0;
  for (const std::string& path : images) {
    auto image = LoadImageFile(path);
    if (!image.ok()) {
      std::fprintf(stderr, "%s: %s\n", path.c_str(), std::string(image.status().message()).c_str());
      ++failures;
      continue;
    }
    v1::Frame frame;
    *frame.mutable_image() = *std::move(image);
    frame.set_classroom_id(classroom);
    frame.set_camera_id("rubictl");
    frame.set_sequence(++sequence);
    const int64_t now_us = absl::ToUnixMicros(absl::Now());
    frame.mutable_capture_time()->set_seconds(now_us / 1000000);
    frame.mutable_capture_time()->set_nanos(static_cast<int32_t>(now_us % 1000000) * 1000);
    auto a = client.AnalyzeFrame(frame);
    if (!a.ok()) {
      std::fprintf(stderr, "%s: %s: %s\n", path.c_str(),
                   absl::StatusCodeToString(a.status().code()).c_str(),
                   std::string(a.status().message()).c_str());
      ++failures;
      continue;
    }
    std::printf("%s: %ux%u, %d face(s), %.1f ms\n", path.c_str(), a->width(), a->height(),
                a->faces_size(), a->timings().total_ms());
    for (int i = 0; i < a->faces_size(); ++i) {
      const v1::FaceAnalysis& f = a->faces(i);
      std::string who;
      if (f.identity().known()) {
        auto it = names.find(f.identity().person_id());
        who = absl::StrFormat("%s (%s)", it != names.end() ? it->second : f.identity().person_id(),
                              f.identity().person_id());
      } else {
        who = "unknown";
      }
      const v1::Expressions& e = f.expressions();
      std::vector<std::pair<float, const char*>> ex = {
          {e.anger(), "anger"},    {e.disgust(), "disgust"}, {e.fear(), "fear"},
          {e.joy(), "joy"},        {e.sadness(), "sadness"}, {e.surprise(), "surprise"},
          {e.neutral(), "neutral"}};
      std::sort(ex.begin(), ex.end(),
                [](const auto& x, const auto& y) { return x.first > y.first; });
      std::printf(
          "  face %d: box %.0f,%.0f %.0fx%.0f score %.2f  identity %s confidence %.2f  "
          "expressions %s %.2f, %s %.2f, %s %.2f  sighting %s\n",
          i + 1, f.box().x(), f.box().y(), f.box().width(), f.box().height(), f.detection_score(),
          who.c_str(), f.identity().confidence(), ex[0].second, ex[0].first, ex[1].second,
          ex[1].first, ex[2].second, ex[2].first, f.sighting_id().c_str());
    }
  }
  return failures == 0 ? 0 : 1;
}

}  // namespace rubi::client
