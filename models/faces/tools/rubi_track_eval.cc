// rubi-track-eval: identity per frame with tracks (models/faces/tracker.h) vs without, on
// sequences built from ORL and Yale (issue 14, item 2), written into docs/faces-results.md
// (section "tracks") with the command:
//   rubi-track-eval --shared ../shared --faceapi var/models/face-api --out docs/faces-results.md
//
// Sequences (5 frames/s, 640x480 grey canvases; a face is a whole ORL image scaled x2 or a Yale
// image scaled x0.8, pasted at a position that moves smoothly from frame to frame):
//   walk      one enrolled person crossing the view; the held-out image changes every 2 frames
//             (ORL: pose; Yale: lighting and expression), frames 7-8 occluded (face covered),
//             frames 12-13 blurred (Gaussian, sigma 5).
//   crossing  two enrolled people walking towards each other and past (the right one in front
//             while they overlap).
//   cameras   one enrolled person seen by two cameras at once (different held-out images and
//             paths): one tracker per camera, as rubid keeps per camera and stream.
//   stranger  a person nobody enrolled walking across (correct answer: unknown).
// Enrolment: ORL subjects s1-s30, images 1-3 (s31-s40 are the strangers); Yale: all 15 subjects,
// normal / glasses / noglasses (no strangers). The identity threshold is the calibrated default.
// A detection belongs to the pasted face whose rectangle holds its centre (the front one when
// two overlap). Per frame "correct" = the answered label (a person, or unknown) is the truth.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "models/faces/pipeline.h"
#include "models/faces/tools/results_file.h"
#include "models/faces/tracker.h"

namespace {

namespace fs = std::filesystem;
using namespace rubi::faces;  // NOLINT: a tool's main file

constexpr int kWidth = 640, kHeight = 480;
constexpr int kFrameMs = 200;

struct Subject {
  std::string id;
  std::vector<cv::Mat> enrol, held_out;  // grey, already scaled for pasting
};

// One face in one frame of one camera: which image where, and how it is spoiled.
struct Placement {
  std::string truth;  // person id, "" = stranger
  const cv::Mat* image = nullptr;
  cv::Point2f centre;
  bool occluded = false, blurred = false;
  int key = 0;  // the (sequence, camera, person) this face is
};

struct Frame {
  std::string camera;
  absl::Time time;
  std::vector<Placement> faces;  // back to front
};

struct Sequence {
  std::string kind;
  std::vector<Frame> frames;
};

cv::Mat Scaled(const cv::Mat& m, double f) {
  cv::Mat out;
  cv::resize(m, out, cv::Size(), f, f, f > 1 ? cv::INTER_CUBIC : cv::INTER_AREA);
  return out;
}

std::vector<Subject> LoadOrl(const fs::path& dir, int enrolled, std::vector<Subject>* strangers) {
  std::vector<Subject> out;
  for (int s = 1; s <= 40; ++s) {
    Subject sub;
    sub.id = "s" + std::to_string(s);
    for (int i = 1; i <= 10; ++i) {
      cv::Mat m =
          cv::imread((dir / sub.id / (std::to_string(i) + ".pgm")).string(), cv::IMREAD_GRAYSCALE);
      if (m.empty()) return {};
      (i <= 3 ? sub.enrol : sub.held_out).push_back(Scaled(m, 2.0));
    }
    (s <= enrolled ? out : *strangers).push_back(std::move(sub));
  }
  return out;
}

std::vector<Subject> LoadYale(const fs::path& dir) {
  std::map<std::string, Subject> by_id;
  std::vector<fs::path> files;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const fs::path& p : files) {
    const std::string name = p.filename().string();  // subjectNN.condition.png
    const size_t a = name.find('.'), b = name.rfind('.');
    if (a == std::string::npos || b <= a) continue;
    cv::Mat m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
    if (m.empty()) continue;
    const std::string who = name.substr(0, a), cond = name.substr(a + 1, b - a - 1);
    Subject& s = by_id[who];
    s.id = who;
    const bool enrol = cond == "normal" || cond == "glasses" || cond == "noglasses";
    (enrol ? s.enrol : s.held_out).push_back(Scaled(m, 0.8));
  }
  std::vector<Subject> out;
  for (auto& [id, s] : by_id) {
    if (!s.enrol.empty() && !s.held_out.empty()) out.push_back(std::move(s));
  }
  return out;
}

// A walk from `from` to `to` over n frames starting at t0; the image changes every 2 frames.
void Walk(Sequence* seq, const std::string& camera, const Subject& s, bool stranger,
          cv::Point2f from, cv::Point2f to, int n, int key, bool spoil, size_t image_offset) {
  if (seq->frames.size() < static_cast<size_t>(n)) seq->frames.resize(n);
  for (int i = 0; i < n; ++i) {
    Frame& f = seq->frames[i];
    f.camera = camera;
    f.time = absl::FromUnixMillis(1700000000000 + int64_t{kFrameMs} * i);
    Placement p;
    p.truth = stranger ? "" : s.id;
    p.image = &s.held_out[(image_offset + i / 2) % s.held_out.size()];
    const float u = n > 1 ? static_cast<float>(i) / (n - 1) : 0.0f;
    p.centre = from + (to - from) * u;
    p.occluded = spoil && (i == 7 || i == 8);
    p.blurred = spoil && (i == 12 || i == 13);
    p.key = key;
    f.faces.push_back(p);
  }
}

cv::Rect FaceRect(const Placement& p) {
  return cv::Rect(static_cast<int>(p.centre.x - p.image->cols / 2.0f),
                  static_cast<int>(p.centre.y - p.image->rows / 2.0f), p.image->cols,
                  p.image->rows);
}

cv::Mat Render(const Frame& f, std::mt19937& rng) {
  cv::Mat canvas(kHeight, kWidth, CV_8UC1);
  cv::randn(canvas, 128, 6);
  (void)rng;
  for (const Placement& p : f.faces) {
    const cv::Rect r = FaceRect(p) & cv::Rect(0, 0, kWidth, kHeight);
    if (r.area() <= 0) continue;
    const cv::Rect src(r.x - FaceRect(p).x, r.y - FaceRect(p).y, r.width, r.height);
    cv::Mat face = (*p.image)(src).clone();
    if (p.blurred) cv::GaussianBlur(face, face, cv::Size(0, 0), 5.0);
    if (p.occluded) face.setTo(110);
    face.copyTo(canvas(r));
  }
  return canvas;
}

struct Tally {
  int faces = 0, correct = 0, label_switches = 0, id_switches = 0, computed = 0;
  int truth_faces = 0;  // visible faces of the sequences (detected or not)
  double ms = 0;
  int frames = 0;
};

// Runs every sequence once without tracks and once with; fills the two tallies (per kind too).
bool Run(FacePipeline& pipeline, const IdentityClassifier* clf, const std::vector<Sequence>& seqs,
         std::map<std::string, std::pair<Tally, Tally>>* by_kind) {
  std::mt19937 rng(7);
  for (const Sequence& seq : seqs) {
    std::vector<cv::Mat> frames;
    for (const Frame& f : seq.frames) frames.push_back(Render(f, rng));
    for (int tracked = 0; tracked < 2; ++tracked) {
      Tally& t = tracked ? (*by_kind)[seq.kind].second : (*by_kind)[seq.kind].first;
      std::map<std::string, FaceTracker> trackers;
      std::map<int, std::string> last_label;
      std::map<int, uint64_t> last_track;
      for (size_t fi = 0; fi < seq.frames.size(); ++fi) {
        const Frame& f = seq.frames[fi];
        for (const Placement& p : f.faces) t.truth_faces += p.occluded ? 0 : 1;
        FaceTracker* tracker = tracked ? &trackers[f.camera] : nullptr;
        std::vector<FaceTracker::Assignment> assignments;
        AnalyzeOptions options;
        if (tracker) {
          options.skip_identity = [&](const std::vector<AnalyzedFace>& faces) {
            assignments = tracker->Associate(f.time, faces);
            std::vector<bool> skip;
            for (const auto& a : assignments) skip.push_back(a.skip_identity);
            return skip;
          };
        }
        const auto t0 = std::chrono::steady_clock::now();
        auto r = pipeline.Analyze(frames[fi], clf, options);
        if (!r.ok()) {
          std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
          return false;
        }
        std::vector<FaceTracker::Decision> decisions;
        if (tracker) decisions = tracker->Observe(assignments, r->faces);
        t.ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                    .count();
        ++t.frames;
        for (size_t i = 0; i < r->faces.size(); ++i) {
          const AnalyzedFace& face = r->faces[i];
          t.computed += face.feature.empty() ? 0 : 1;
          const cv::Point2f c(face.detection.box.x + face.detection.box.width / 2,
                              face.detection.box.y + face.detection.box.height / 2);
          const Placement* truth = nullptr;
          for (const Placement& p : f.faces) {  // the front-most holding the centre
            if (!p.occluded && FaceRect(p).contains(c)) truth = &p;
          }
          if (truth == nullptr) continue;  // a detection on nobody
          const std::optional<IdentityResult>& id = tracker ? decisions[i].identity : face.identity;
          const std::string label = id && id->known ? id->person_id : "";
          ++t.faces;
          t.correct += label == truth->truth ? 1 : 0;
          auto l = last_label.find(truth->key);
          if (l != last_label.end() && l->second != label) ++t.label_switches;
          last_label[truth->key] = label;
          if (tracker) {
            auto k = last_track.find(truth->key);
            if (k != last_track.end() && k->second != decisions[i].track_id) ++t.id_switches;
            last_track[truth->key] = decisions[i].track_id;
          }
        }
      }
    }
  }
  return true;
}

std::vector<Sequence> BuildSequences(const std::vector<Subject>& enrolled,
                                     const std::vector<Subject>& strangers, int walks,
                                     int crossings, int cameras) {
  std::vector<Sequence> out;
  int key = 0;
  const float y = kHeight / 2.0f;
  for (int i = 0; i < walks && i < static_cast<int>(enrolled.size()); ++i) {
    Sequence s{"walk", {}};
    Walk(&s, "cam-a", enrolled[i], false, {130, y}, {510, y + 20}, 20, ++key, true, 0);
    out.push_back(std::move(s));
  }
  for (int i = 0; i < crossings && 2 * i + 1 < static_cast<int>(enrolled.size()); ++i) {
    Sequence s{"crossing", {}};
    const Subject& a = enrolled[(2 * i) % enrolled.size()];
    const Subject& b = enrolled[(2 * i + 1) % enrolled.size()];
    Walk(&s, "cam-a", a, false, {110, y - 10}, {530, y + 10}, 20, ++key, false, 0);
    Walk(&s, "cam-a", b, false, {530, y + 10}, {110, y - 10}, 20, ++key, false, 3);
    out.push_back(std::move(s));
  }
  for (int i = 0; i < cameras && i < static_cast<int>(enrolled.size()); ++i) {
    const Subject& a = enrolled[(enrolled.size() - 1 - i) % enrolled.size()];
    Sequence s{"cameras", {}};
    Sequence second{"cameras", {}};
    Walk(&s, "cam-a", a, false, {150, y}, {450, y}, 15, ++key, false, 0);
    Walk(&second, "cam-b", a, false, {480, y + 10}, {200, y - 10}, 15, ++key, false, 4);
    // Interleave the two cameras' frames (one stream carrying both).
    Sequence both{"cameras", {}};
    for (size_t f = 0; f < s.frames.size(); ++f) {
      both.frames.push_back(s.frames[f]);
      both.frames.push_back(second.frames[f]);
    }
    out.push_back(std::move(both));
  }
  for (const Subject& st : strangers) {
    Sequence s{"stranger", {}};
    Walk(&s, "cam-a", st, true, {140, y + 10}, {500, y - 10}, 15, ++key, false, 0);
    out.push_back(std::move(s));
  }
  return out;
}

std::string Row(const std::string& name, const Tally& t, bool tracked) {
  return absl::StrFormat("| %s | %d | %.1f%% | %d | %s | %d / %d | %.1f |", name, t.faces,
                         t.faces ? 100.0 * t.correct / t.faces : 0.0, t.label_switches,
                         tracked ? absl::StrFormat("%d", t.id_switches) : "-", t.computed, t.faces,
                         t.frames ? t.ms / t.frames : 0.0);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rubi-track-eval: identity per frame with and without face tracks"};
  fs::path shared = "../shared", faceapi = "var/models/face-api";
  std::string out;
  app.add_option("--shared", shared, "the shared folder with data/faces/{orl,yale}");
  app.add_option("--faceapi", faceapi, "face-api weights (scripts/fetch-face-models.sh)");
  app.add_option("--out", out, "Markdown file to write the 'tracks' section into");
  CLI11_PARSE(app, argc, argv);

  PipelineConfig config;
  config.detector.faceapi_dir = faceapi;
  config.detector.kind = DetectorKind::kTinyFaceDetector;
  config.workers = 1;
  auto pipeline = FacePipeline::Create(config);
  if (!pipeline.ok()) {
    std::fprintf(stderr, "%s\n", pipeline.status().ToString().c_str());
    return 1;
  }
  std::string md = absl::StrFormat(
      "Command: `rubi-track-eval --shared ../shared --faceapi var/models/face-api --out "
      "docs/faces-results.md` (models/faces/tools/rubi_track_eval.cc has the sequences: 5 "
      "frames/s, faces moving across 640x480 frames with pose or lighting changes, an occlusion "
      "and a blur in each walk, crossings, one person on two cameras, strangers). Tiny "
      "detector (input 320), deep identity with its calibrated threshold, default tracker "
      "options (lost timeout 1 s, settled after 3 frames leading by 1.5, a settled track's "
      "descriptor every 8th frame). Correct = the answered label (person or unknown) is the "
      "truth, over detected faces; label switches = changes of the answered label between "
      "consecutive detected frames of one face; ID switches = changes of its track id. "
      "ms/frame is the in-process pipeline (+ tracker) time on one worker; the load on the "
      "machine is stated below.\n\n");
  bool any = false;
  for (const std::string& dataset : {std::string("ORL"), std::string("Yale")}) {
    std::vector<Subject> strangers;
    std::vector<Subject> enrolled = dataset == "ORL"
                                        ? LoadOrl(shared / "data/faces/orl", 30, &strangers)
                                        : LoadYale(shared / "data/faces/yale/png");
    if (enrolled.empty()) {
      std::fprintf(stderr, "%s not found under %s; skipped\n", dataset.c_str(),
                   shared.string().c_str());
      continue;
    }
    std::vector<LabelledFeature> train;
    for (const Subject& s : enrolled) {
      for (const cv::Mat& m : s.enrol) {
        auto f = (*pipeline)->EnrollmentFeature(m, true);
        if (f.ok()) train.push_back({s.id, *f});
      }
    }
    auto clf = TrainIdentityClassifier(config.identity, train);
    if (!clf.ok()) {
      std::fprintf(stderr, "%s\n", clf.status().ToString().c_str());
      return 1;
    }
    const std::vector<Sequence> seqs = dataset == "ORL"
                                           ? BuildSequences(enrolled, strangers, 20, 10, 8)
                                           : BuildSequences(enrolled, {}, 15, 5, 5);
    std::map<std::string, std::pair<Tally, Tally>> by_kind;
    if (!Run(**pipeline, clf->get(), seqs, &by_kind)) return 1;
    absl::StrAppendFormat(&md,
                          "**%s** (%d enrolled, %d features; %d sequences)\n\n"
                          "| sequences | faces | correct | label switches | ID switches | "
                          "descriptors computed | ms/frame |\n|---|---|---|---|---|---|---|\n",
                          dataset, enrolled.size(), train.size(), seqs.size());
    Tally all[2];
    for (const auto& [kind, tallies] : by_kind) {
      for (int m = 0; m < 2; ++m) {
        const Tally& t = m ? tallies.second : tallies.first;
        Tally& a = all[m];
        a.faces += t.faces, a.correct += t.correct, a.label_switches += t.label_switches;
        a.id_switches += t.id_switches, a.computed += t.computed, a.ms += t.ms;
        a.frames += t.frames;
      }
      absl::StrAppend(&md, Row(kind + ", no tracks", tallies.first, false), "\n",
                      Row(kind + ", tracks", tallies.second, true), "\n");
    }
    absl::StrAppend(&md, Row("**all, no tracks**", all[0], false), "\n",
                    Row("**all, tracks**", all[1], true), "\n\n");
    std::printf("%s: per-frame correct %.1f%% without tracks, %.1f%% with; ID switches %d\n",
                dataset.c_str(), 100.0 * all[0].correct / std::max(1, all[0].faces),
                100.0 * all[1].correct / std::max(1, all[1].faces), all[1].id_switches);
    any = true;
  }
  if (!any) return 1;
  std::fputs(md.c_str(), stdout);
  if (!out.empty() && !rubi::faces::tools::WriteResultsSection(out, "tracks", md)) {
    std::fprintf(stderr, "cannot write %s\n", out.c_str());
    return 1;
  }
  return 0;
}
