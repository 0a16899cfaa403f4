// GERMS layout -> track dataset (strict: every problem names file and line).
#include "models/aor_learn/germs.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <numbers>
#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace rubi::aor::learn {
namespace {

namespace fs = std::filesystem;

struct ListedTrack {
  std::string list_pos;  // "train.txt:3", for messages
  std::string arm_name, name, label;
  Split split = Split::kTrain;
};

struct Row {
  int line = 0;
  long frame = 0;
  double angle = 0;
  std::optional<std::array<double, 4>> box;
  std::string image;  // relative to the track directory; empty: default name
};

struct ParsedTrack {
  ListedTrack listed;
  fs::path dir, annotations;
  std::vector<Row> rows;
};

absl::Status At(const fs::path& file, int line, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(file.string(), ":", line, ": ", what));
}

absl::Status ReadList(const fs::path& root, const char* name, Split split,
                      std::vector<ListedTrack>* out, std::set<std::string>* seen) {
  const fs::path file = root / name;
  std::ifstream in(file);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(
        file.string(), ": cannot open (a GERMS directory has train.txt and test.txt)"));
  }
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    const std::string t(absl::StripAsciiWhitespace(line));
    if (t.empty() || t[0] == '#') continue;
    const std::vector<std::string> f = absl::StrSplit(t, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (f.size() != 2) {
      return At(file, n,
                absl::StrCat("expected \"<arm>/<track> <label>\", got ", f.size(), " fields"));
    }
    const std::vector<std::string> p = absl::StrSplit(f[0], '/');
    if (p.size() != 2 || (p[0] != "left" && p[0] != "right") || p[1].empty()) {
      return At(file, n, absl::StrCat("track '", f[0], "' must be left/<name> or right/<name>"));
    }
    ListedTrack lt{absl::StrCat(name, ":", n), p[0], p[1], f[1], split};
    if (!seen->insert(f[0]).second)
      return At(file, n, absl::StrCat("track '", f[0], "' listed twice"));
    out->push_back(std::move(lt));
  }
  return absl::OkStatus();
}

bool ParseDouble(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

absl::Status ReadAnnotations(ParsedTrack* t) {
  const fs::path& file = t->annotations;
  std::ifstream in(file);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(file.string(), ": annotation file missing (track ",
                                            t->listed.arm_name, "/", t->listed.name, ", listed at ",
                                            t->listed.list_pos, ")"));
  }
  std::string line;
  int n = 0;
  std::map<std::string, int> col;
  size_t width = 0;
  while (std::getline(in, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (absl::StripAsciiWhitespace(line).empty()) continue;
    std::vector<std::string> f = absl::StrSplit(line, ',');
    for (auto& s : f) s = std::string(absl::StripAsciiWhitespace(s));
    if (col.empty()) {
      for (size_t i = 0; i < f.size(); ++i) {
        if (!col.emplace(f[i], static_cast<int>(i)).second) {
          return At(file, n, absl::StrCat("column '", f[i], "' appears twice"));
        }
      }
      const std::string have = absl::StrJoin(f, ",");
      for (const char* need : {"frame", "wrist_angle"}) {
        if (!col.count(need)) {
          return At(file, n, absl::StrCat("missing column '", need, "' (header has: ", have, ")"));
        }
      }
      const int boxes =
          static_cast<int>(col.count("x") + col.count("y") + col.count("w") + col.count("h"));
      if (boxes != 0 && boxes != 4) {
        return At(file, n,
                  absl::StrCat("bounding box needs all of x, y, w, h (header has: ", have, ")"));
      }
      width = f.size();
      continue;
    }
    if (f.size() != width) {
      return At(file, n, absl::StrCat(f.size(), " fields, the header has ", width));
    }
    Row r;
    r.line = n;
    double fr = 0;
    if (!ParseDouble(f[col["frame"]], &fr) || fr < 0 || fr != std::floor(fr) || fr > 1e9) {
      return At(file, n, absl::StrCat("frame '", f[col["frame"]], "' is not an integer >= 0"));
    }
    r.frame = static_cast<long>(fr);
    const std::string& a = f[col["wrist_angle"]];
    if (!ParseDouble(a, &r.angle) || !std::isfinite(r.angle)) {
      return At(file, n, absl::StrCat("wrist_angle '", a, "' is not a finite number"));
    }
    if (col.count("x")) {
      std::array<double, 4> b;
      const char* names[4] = {"x", "y", "w", "h"};
      for (int k = 0; k < 4; ++k) {
        const std::string& s = f[col[names[k]]];
        if (!ParseDouble(s, &b[k]) || !std::isfinite(b[k])) {
          return At(file, n, absl::StrCat(names[k], " '", s, "' is not a finite number"));
        }
      }
      if (b[2] <= 0 || b[3] <= 0) {
        return At(file, n,
                  absl::StrCat("bounding box w x h = ", b[2], " x ", b[3], " has no area"));
      }
      r.box = b;
    }
    if (col.count("image")) {
      r.image = f[col["image"]];
      if (r.image.empty()) return At(file, n, "image is empty");
    }
    t->rows.push_back(std::move(r));
  }
  if (col.empty()) {
    return At(file, 1, "empty file; expected a header with frame and wrist_angle");
  }
  std::stable_sort(t->rows.begin(), t->rows.end(),
                   [](const Row& a, const Row& b) { return a.frame < b.frame; });
  for (size_t i = 1; i < t->rows.size(); ++i) {
    if (t->rows[i].frame == t->rows[i - 1].frame) {
      return At(file, t->rows[i].line,
                absl::StrCat("frame ", t->rows[i].frame, " repeats line ", t->rows[i - 1].line));
    }
  }
  return absl::OkStatus();
}

// The image of a row: the `image` column, else frames/<6 digits>.png or .jpg.
absl::StatusOr<fs::path> RowImage(const ParsedTrack& t, const Row& r) {
  if (!r.image.empty()) {
    const fs::path p = t.dir / r.image;
    if (fs::is_regular_file(p)) return p;
    return absl::NotFoundError(
        absl::StrFormat("%s:%d: image %s missing", t.annotations.string(), r.line, p.string()));
  }
  const std::string stem = absl::StrFormat("frames/%06d", r.frame);
  for (const char* ext : {".png", ".jpg"}) {
    const fs::path p = t.dir / (stem + ext);
    if (fs::is_regular_file(p)) return p;
  }
  return absl::NotFoundError(absl::StrFormat("%s:%d: image for frame %d missing (looked for %s)",
                                             t.annotations.string(), r.line, r.frame,
                                             (t.dir / (stem + ".png|.jpg")).string()));
}

}  // namespace

absl::StatusOr<TrackDataset> ImportGerms(const GermsImportOptions& o,
                                         const std::function<void(const std::string&)>& progress) {
  if (o.frame_step < 1) {
    return absl::InvalidArgumentError(absl::StrCat("frame_step = ", o.frame_step, " must be >= 1"));
  }
  if (o.max_side != 0 && o.max_side < 16) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_side = ", o.max_side, " must be 0 (keep originals) or >= 16"));
  }
  std::vector<ListedTrack> listed;
  std::set<std::string> seen;
  for (auto [name, split] : {std::pair{"train.txt", Split::kTrain}, {"test.txt", Split::kTest}}) {
    absl::Status st = ReadList(o.germs_dir, name, split, &listed, &seen);
    if (!st.ok()) return st;
  }
  TrackDataset ds;
  ds.dir = o.out_dir;
  std::map<std::string, int> label_index;
  for (const ListedTrack& t : listed) {
    if (t.split == Split::kTrain && label_index.emplace(t.label, ds.labels.size()).second) {
      ds.labels.push_back(t.label);
    }
  }
  if (ds.labels.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat((o.germs_dir / "train.txt").string(), ": lists no tracks"));
  }
  bool any_test = false;
  for (const ListedTrack& t : listed) {
    if (t.split != Split::kTest) continue;
    any_test = true;
    if (!label_index.count(t.label)) {
      return absl::InvalidArgumentError(absl::StrCat((o.germs_dir / t.list_pos).string(),
                                                     ": label '", t.label,
                                                     "' has no track in train.txt"));
    }
  }
  if (!any_test) {
    return absl::InvalidArgumentError(
        absl::StrCat((o.germs_dir / "test.txt").string(), ": lists no tracks"));
  }
  // Annotations first (cheap), so a typo fails before any image is decoded.
  std::vector<ParsedTrack> tracks;
  double lo[kNumArms] = {INFINITY, INFINITY}, hi[kNumArms] = {-INFINITY, -INFINITY};
  for (const ListedTrack& lt : listed) {
    ParsedTrack t;
    t.listed = lt;
    t.dir = o.germs_dir / lt.arm_name / lt.name;
    t.annotations = t.dir / "annotations.csv";
    absl::Status st = ReadAnnotations(&t);
    if (!st.ok()) return st;
    std::vector<Row> kept;
    for (size_t i = 0; i < t.rows.size(); i += o.frame_step) kept.push_back(t.rows[i]);
    t.rows = std::move(kept);
    const std::string where =
        absl::StrCat(t.annotations.string(), " (track listed at ", lt.list_pos, ")");
    if (t.rows.empty()) return absl::InvalidArgumentError(absl::StrCat(where, ": no frames"));
    if (t.rows.size() == 1) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": one frame",
                                                     o.frame_step > 1 ? " after --frame-step" : "",
                                                     "; actions need at least two"));
    }
    const int arm = lt.arm_name == "left" ? 0 : 1;
    for (const Row& r : t.rows)
      lo[arm] = std::min(lo[arm], r.angle), hi[arm] = std::max(hi[arm], r.angle);
    tracks.push_back(std::move(t));
  }
  for (int arm = 0; arm < kNumArms; ++arm) {
    if (lo[arm] == hi[arm]) {
      return absl::InvalidArgumentError(
          absl::StrCat(o.germs_dir.string(), ": every ", ArmName(static_cast<Arm>(arm)),
                       " arm frame has wrist angle ", lo[arm], "; the wrist must rotate"));
    }
    ds.arm_range[arm] = AngleRange{0.0, std::numbers::pi};
  }
  std::error_code ec;
  fs::create_directories(o.out_dir / (o.max_side > 0 ? "img" : ""), ec);
  if (ec) return absl::InternalError(absl::StrCat(o.out_dir.string(), ": ", ec.message()));
  const fs::path out_abs = fs::absolute(o.out_dir);
  const auto start = std::chrono::steady_clock::now();
  for (size_t k = 0; k < tracks.size(); ++k) {
    const ParsedTrack& t = tracks[k];
    const int arm = t.listed.arm_name == "left" ? 0 : 1;
    ImageTrack tr;
    tr.id = absl::StrCat(t.listed.arm_name, "/", t.listed.name);
    tr.label = label_index.at(t.listed.label);
    tr.arm = static_cast<Arm>(arm);
    tr.split = t.listed.split;
    for (const Row& r : t.rows) {
      absl::StatusOr<fs::path> img_path = RowImage(t, r);
      if (!img_path.ok()) return img_path.status();
      cv::Mat img = cv::imread(img_path->string(), cv::IMREAD_COLOR);
      if (img.empty()) {
        return absl::DataLossError(absl::StrFormat("%s:%d: image %s is corrupt or not an image",
                                                   t.annotations.string(), r.line,
                                                   img_path->string()));
      }
      ImageFrame fr;
      fr.angle = (r.angle - lo[arm]) / (hi[arm] - lo[arm]) * std::numbers::pi;
      const double s =
          o.max_side > 0
              ? std::min(1.0, static_cast<double>(o.max_side) / std::max(img.cols, img.rows))
              : 1.0;
      const int W = static_cast<int>(std::lround(img.cols * s)),
                H = static_cast<int>(std::lround(img.rows * s));
      if (r.box) {
        const auto& b = *r.box;
        if (b[0] < 0 || b[1] < 0 || b[0] + b[2] > img.cols + 1e-6 ||
            b[1] + b[3] > img.rows + 1e-6) {
          return At(t.annotations, r.line,
                    absl::StrCat("bounding box (", b[0], ", ", b[1], ", ", b[2], ", ", b[3],
                                 ") lies outside the ", img.cols, "x", img.rows, " image"));
        }
        const int x0 = static_cast<int>(std::floor(b[0] * s)),
                  y0 = static_cast<int>(std::floor(b[1] * s));
        const int x1 = std::min(W, static_cast<int>(std::ceil((b[0] + b[2]) * s)));
        const int y1 = std::min(H, static_cast<int>(std::ceil((b[1] + b[3]) * s)));
        fr.bbox = cv::Rect(x0, y0, std::max(1, x1 - x0), std::max(1, y1 - y0));
      }
      if (o.max_side > 0) {
        fr.image = absl::StrFormat("img/%s_%s_%06d.png", t.listed.arm_name, t.listed.name, r.frame);
        cv::Mat small = img;
        if (s < 1.0) cv::resize(img, small, cv::Size(W, H), 0, 0, cv::INTER_AREA);
        if (!cv::imwrite((o.out_dir / fr.image).string(), small)) {
          return absl::InternalError(
              absl::StrCat((o.out_dir / fr.image).string(), ": cannot write image"));
        }
      } else {
        fr.image = fs::relative(fs::absolute(*img_path), out_abs).string();
      }
      tr.frames.push_back(std::move(fr));
    }
    std::stable_sort(tr.frames.begin(), tr.frames.end(),
                     [](const ImageFrame& a, const ImageFrame& b) { return a.angle < b.angle; });
    ds.tracks.push_back(std::move(tr));
    if (progress &&
        ((k + 1) % std::max<size_t>(1, tracks.size() / 10) == 0 || k + 1 == tracks.size())) {
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const double done = (k + 1.0) / tracks.size();
      progress(absl::StrFormat("germs: %d/%d tracks, elapsed %.1fs ETA %.1fs", k + 1, tracks.size(),
                               el, el * (1 - done) / done));
    }
  }
  absl::Status st = WriteTrackDataset(ds);
  if (!st.ok()) return st;
  // The reader's structural checks on what we wrote (images were decoded above).
  absl::StatusOr<TrackDataset> back = ReadTrackDataset(o.out_dir, false);
  if (!back.ok()) return back.status();
  return back;
}

}  // namespace rubi::aor::learn
