// rubi-faces-openset: the open-set identity decision on ORL and Yale (issue 14, item 6) - the ROC
// of each candidate (deep, classic, fused) and the tuning of the threshold calibration
// (OpenSetCalibration, identity.h) on one split of subjects, reported on a disjoint split. Also
// face-api's age estimate on those (all adult) faces. Writes the sections "openset" and "age" of
// docs/faces-results.md and the plots docs/img/faces-openset-{orl,yale}-roc.png:
//   rubi-faces-openset --shared ../shared --faceapi var/models/face-api --out docs/faces-results.md
//
// Faces go in the way a classroom sees them: enrolment images as rubid's EnrollPerson takes them
// (ORL: the pre-cropped image with is_face_crop; Yale: the scene, exactly one face), tests as
// AnalyzeFrame does (ORL crops centred on a grey canvas three times their size; Yale scenes as
// they are), the largest detected face.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "models/faces/identity.h"
#include "models/faces/pipeline.h"
#include "models/faces/tools/results_file.h"

namespace {

namespace fs = std::filesystem;
using namespace rubi::faces;  // NOLINT: a tool's main file

struct Image {
  std::string person;  // ORL "s7", Yale "subject07"
  int person_no = 0;
  std::string tag;  // ORL "1".."10"; Yale the condition
  cv::Mat pixels;
  bool enrol = false;                // an enrolment image of its person
  std::vector<float> enrol_feature;  // fused (empty: refused)
  std::vector<float> test_feature;   // fused, largest face (empty: no face)
  std::optional<AgeGender> age;      // of the largest face
};

std::vector<Image> LoadOrl(const fs::path& dir) {
  std::vector<Image> out;
  for (int s = 1; s <= 40; ++s) {
    for (int i = 1; i <= 10; ++i) {
      const fs::path p = dir / ("s" + std::to_string(s)) / (std::to_string(i) + ".pgm");
      cv::Mat m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
      if (m.empty()) return {};
      Image im;
      im.person = "s" + std::to_string(s);
      im.person_no = s;
      im.tag = std::to_string(i);
      im.pixels = m;
      im.enrol = i <= 5;
      out.push_back(std::move(im));
    }
  }
  return out;
}

std::vector<Image> LoadYale(const fs::path& dir) {
  std::vector<Image> out;
  std::error_code ec;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const fs::path& p : files) {
    const std::string name = p.filename().string();  // subjectNN.condition.png
    const size_t a = name.find('.'), b = name.rfind('.');
    if (a == std::string::npos || b <= a || name.rfind("subject", 0) != 0) continue;
    cv::Mat m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
    if (m.empty()) continue;
    const std::string tag = name.substr(a + 1, b - a - 1);
    const bool enrol = tag == "normal" || tag == "glasses" || tag == "noglasses";
    Image im;
    im.person = name.substr(0, a);
    im.person_no = std::stoi(name.substr(7, a - 7));
    im.tag = tag;
    im.pixels = m;
    im.enrol = enrol;
    out.push_back(std::move(im));
  }
  return out;
}

// An ORL crop centred on a grey canvas three times its size (what a camera frame would hold).
cv::Mat OnCanvas(const cv::Mat& crop) {
  cv::Mat out;
  cv::copyMakeBorder(crop, out, crop.rows, crop.rows, crop.cols, crop.cols, cv::BORDER_CONSTANT,
                     cv::Scalar::all(128));
  return out;
}

// Per-frame stage times of the test frames with exactly one face (ms): age/gender and landmarks.
std::vector<double> age_ms, landmark_ms;

bool ComputeFeatures(FacePipeline& p, std::vector<Image>& imgs, bool orl) {
  for (Image& im : imgs) {
    if (im.enrol) {
      auto f = p.EnrollmentFeature(im.pixels, orl);
      if (f.ok()) im.enrol_feature = *f;
    }
    auto r = p.Analyze(orl ? OnCanvas(im.pixels) : im.pixels, nullptr);
    if (!r.ok()) {
      std::fprintf(stderr, "%s/%s: %s\n", im.person.c_str(), im.tag.c_str(),
                   r.status().ToString().c_str());
      return false;
    }
    if (r->faces.size() == 1) {
      age_ms.push_back(r->times.age_gender_ms);
      landmark_ms.push_back(r->times.landmarks_ms);
    }
    if (!r->faces.empty()) {  // largest first
      im.test_feature = r->faces[0].feature;
      im.age = r->faces[0].age_gender;
    }
  }
  return true;
}

// The part of a fused feature a pipeline uses.
std::vector<float> Part(IdentityPipeline p, const std::vector<float>& fused) {
  if (fused.empty() || p == IdentityPipeline::kFused) return fused;
  if (p == IdentityPipeline::kDeep) return {fused.begin(), fused.begin() + kDeepDims};
  return {fused.begin() + kDeepDims, fused.end()};
}

struct Split {
  std::string name;
  int enrolled_lo, enrolled_hi, strangers_lo, strangers_hi;  // person numbers, inclusive
};

struct Scores {
  int enrolled = 0, enrol_features = 0;
  std::vector<std::pair<float, bool>> genuine;  // distance, nearest is the right person
  std::vector<float> strangers;
  int genuine_no_face = 0, strangers_no_face = 0;
  HeldOutDistances held_out;
};

// Trains on the split's enrolment images (threshold set aside) and scores its tests: the
// enrolled people's non-enrolment images and every image of the strangers.
Scores Score(IdentityPipeline p, const std::vector<Image>& imgs, const Split& s) {
  Scores out;
  std::vector<LabelledFeature> train;
  std::set<std::string> people;
  for (const Image& im : imgs) {
    if (im.person_no >= s.enrolled_lo && im.person_no <= s.enrolled_hi && im.enrol &&
        !im.enrol_feature.empty()) {
      train.push_back({im.person, Part(p, im.enrol_feature)});
      people.insert(im.person);
    }
  }
  out.enrolled = static_cast<int>(people.size());
  out.enrol_features = static_cast<int>(train.size());
  IdentityTrainOptions o;
  o.threshold_override = std::numeric_limits<float>::infinity();
  auto clf = TrainIdentityClassifier(p, train, o);
  if (!clf.ok()) return out;
  out.held_out = HeldOutIdentityDistances(p, train);
  for (const Image& im : imgs) {
    const bool enrolled = im.person_no >= s.enrolled_lo && im.person_no <= s.enrolled_hi;
    const bool stranger = im.person_no >= s.strangers_lo && im.person_no <= s.strangers_hi;
    if ((!enrolled || im.enrol) && !stranger) continue;
    if (im.test_feature.empty()) {
      ++(enrolled ? out.genuine_no_face : out.strangers_no_face);
      continue;
    }
    const IdentityResult r = (*clf)->Classify(Part(p, im.test_feature));
    if (enrolled) {
      out.genuine.push_back({r.distance, r.person_id == im.person});
    } else {
      out.strangers.push_back(r.distance);
    }
  }
  return out;
}

struct Operating {
  float threshold = 0;
  double false_reject = 0, misnamed = 0, strangers_rejected = 0;
};

Operating At(const Scores& s, float t) {
  Operating o;
  o.threshold = t;
  int rejected = 0, wrong = 0, srej = 0;
  for (const auto& [d, right] : s.genuine) {
    rejected += d > t;
    wrong += d <= t && !right;
  }
  for (float d : s.strangers) srej += d > t;
  o.false_reject = static_cast<double>(rejected) / std::max<size_t>(s.genuine.size(), 1);
  o.misnamed = static_cast<double>(wrong) / std::max<size_t>(s.genuine.size(), 1);
  o.strangers_rejected = static_cast<double>(srej) / std::max<size_t>(s.strangers.size(), 1);
  return o;
}

float Fallback(IdentityPipeline p) {
  switch (p) {
    case IdentityPipeline::kClassic:
      return kClassicFallbackThreshold;
    case IdentityPipeline::kDeep:
      return kDeepFallbackThreshold;
    case IdentityPipeline::kFused:
      return kFusedFallbackThreshold;
  }
  return 0;
}

Operating Calibrated(IdentityPipeline p, const Scores& s, double toward) {
  OpenSetCalibration c = DefaultCalibration(p);
  c.toward_impostors = toward;
  return At(s, CalibrateOpenSetThreshold(s.held_out, Fallback(p), c));
}

// The goal: strangers rejected >= 90% and false rejections <= 5%; the margin to it (> 0: met).
double Margin(const Operating& o) {
  return std::min(o.strangers_rejected - 0.90, 0.05 - o.false_reject);
}

// ROC over the thresholds: (FAR = strangers accepted, TAR = genuine accepted and named right).
std::vector<std::array<double, 2>> Roc(const Scores& s) {
  std::vector<float> ts = {-1.0f};
  for (const auto& g : s.genuine) ts.push_back(g.first);
  for (float d : s.strangers) ts.push_back(d);
  std::sort(ts.begin(), ts.end());
  ts.push_back(std::numeric_limits<float>::infinity());
  std::vector<std::array<double, 2>> rows;
  for (float t : ts) {
    const Operating o = At(s, t);
    rows.push_back({1.0 - o.strangers_rejected, 1.0 - o.false_reject - o.misnamed});
  }
  return rows;
}

void PlotRoc(const std::string& title,
             const std::vector<std::pair<std::string, std::vector<std::array<double, 2>>>>& curves,
             const std::vector<std::vector<std::array<double, 2>>>& points, const fs::path& png) {
  const int w = 560, h = 560, m = 60;
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  const auto pt = [&](double far, double tar) {
    return cv::Point(m + static_cast<int>(far * (w - 2 * m)),
                     h - m - static_cast<int>(tar * (h - 2 * m)));
  };
  for (int i = 0; i <= 10; ++i) {
    cv::line(img, pt(i / 10.0, 0), pt(i / 10.0, 1), cv::Scalar(225, 225, 225), 1);
    cv::line(img, pt(0, i / 10.0), pt(1, i / 10.0), cv::Scalar(225, 225, 225), 1);
    cv::putText(img, absl::StrFormat("%.1f", i / 10.0), pt(i / 10.0, 0) + cv::Point(-10, 18),
                cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(0, 0, 0));
    cv::putText(img, absl::StrFormat("%.1f", i / 10.0), pt(0, i / 10.0) + cv::Point(-30, 4),
                cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(0, 0, 0));
  }
  // The goal region: FAR <= 0.10, TAR >= 0.95 (TAR here also excludes misnamed faces).
  cv::rectangle(img, pt(0, 0.95), pt(0.10, 1.0), cv::Scalar(150, 220, 150), cv::FILLED);
  cv::rectangle(img, pt(0, 0), pt(1, 1), cv::Scalar(0, 0, 0), 1);
  const cv::Scalar colours[] = {cv::Scalar(200, 60, 0), cv::Scalar(0, 90, 220),
                                cv::Scalar(40, 160, 40)};
  for (size_t k = 0; k < curves.size(); ++k) {
    const cv::Scalar c = colours[k % 3];
    cv::Point prev = pt(curves[k].second.front()[0], curves[k].second.front()[1]);
    for (const auto& r : curves[k].second) {
      const cv::Point p = pt(r[0], r[1]);
      cv::line(img, prev, p, c, 2, cv::LINE_AA);
      prev = p;
    }
    for (size_t j = 0; j < points[k].size(); ++j) {
      const cv::Point p = pt(points[k][j][0], points[k][j][1]);
      if (j == 0) {
        cv::circle(img, p, 6, c, 2, cv::LINE_AA);
      } else {
        cv::drawMarker(img, p, c, cv::MARKER_SQUARE, 12, 2, cv::LINE_AA);
      }
    }
    cv::putText(img, curves[k].first, cv::Point(w - m - 170, h - m - 60 - 20 * static_cast<int>(k)),
                cv::FONT_HERSHEY_SIMPLEX, 0.5, c, 1, cv::LINE_AA);
  }
  cv::putText(img, title, cv::Point(m, 30), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
  cv::putText(img, "FAR (strangers accepted)", cv::Point(w / 2 - 90, h - 18),
              cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, "TAR", cv::Point(8, h / 2), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0),
              1, cv::LINE_AA);
  cv::putText(img, "circle: old calibration, square: tuned; green: goal",
              cv::Point(m + 10, h - m - 12), cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(80, 80, 80),
              1, cv::LINE_AA);
  std::error_code ec;
  fs::create_directories(png.parent_path(), ec);
  cv::imwrite(png.string(), img);
}

std::string Pct(double v) { return absl::StrFormat("%.1f%%", 100.0 * v); }

// The 1-minute load average (/proc/loadavg), for the record of what the run shared the CPU with.
double LoadAverage() {
  std::FILE* f = std::fopen("/proc/loadavg", "r");
  double v = -1;
  if (f) {
    if (std::fscanf(f, "%lf", &v) != 1) v = -1;
    std::fclose(f);
  }
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Open-set identity candidates and the age estimate on ORL and Yale");
  std::string shared = "../shared", faceapi = "var/models/face-api", out = "docs/faces-results.md";
  app.add_option("--shared", shared, "the shared folder with data/faces/{orl,yale}");
  app.add_option("--faceapi", faceapi, "face-api weights (scripts/fetch-face-models.sh)");
  app.add_option("--out", out, "Markdown file to write the 'openset' and 'age' sections into");
  CLI11_PARSE(app, argc, argv);
  cv::setNumThreads(1);
  const std::string command =
      absl::StrFormat("rubi-faces-openset --shared %s --faceapi %s --out %s", shared, faceapi, out);
  const auto t0 = std::chrono::steady_clock::now();
  const double load_start = LoadAverage();
  std::vector<Image> orl = LoadOrl(fs::path(shared) / "data/faces/orl");
  std::vector<Image> yale = LoadYale(fs::path(shared) / "data/faces/yale/png");
  if (orl.empty() || yale.empty()) {
    std::fprintf(stderr, "ORL or Yale not found under %s/data/faces\n", shared.c_str());
    return 1;
  }
  PipelineConfig c;
  c.detector.faceapi_dir = faceapi;
  c.detector.kind = DetectorKind::kTinyFaceDetector;  // rubid's default (detector auto)
  c.identity = IdentityPipeline::kFused;  // carries both parts: deep = head, classic = tail
  c.expressions = false;
  c.age_gender = AgeGenderMode::kAll;
  c.workers = 1;
  auto pipeline = FacePipeline::Create(c);
  if (!pipeline.ok()) {
    std::fprintf(stderr, "%s\n", pipeline.status().ToString().c_str());
    return 1;
  }
  if (!ComputeFeatures(**pipeline, orl, true) || !ComputeFeatures(**pipeline, yale, false)) {
    return 1;
  }
  std::printf("features computed in %.0f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  std::fflush(stdout);

  struct Dataset {
    std::string name;
    const std::vector<Image>* imgs;
    Split tune, report;
  };
  const std::vector<Dataset> datasets = {
      {"ORL", &orl, {"tune", 1, 15, 16, 20}, {"report", 21, 35, 36, 40}},
      {"Yale", &yale, {"tune", 1, 5, 6, 7}, {"report", 8, 13, 14, 15}}};
  const std::vector<IdentityPipeline> pipelines = {
      IdentityPipeline::kDeep, IdentityPipeline::kClassic, IdentityPipeline::kFused};
  std::vector<double> grid;
  for (int i = 0; i <= 20; ++i) grid.push_back(i / 20.0);

  std::ostringstream md;
  md << "## Open set (rubi-faces-openset)\n\nCommand (from the repo root, build dir on PATH; run "
        "with the other engineers' builds and tests sharing the 2 cores):\n\n```\n"
     << command
     << "\n```\n\n"
        "Goal: >= 90% of strangers rejected while <= 5% of enrolled people's faces are falsely "
        "rejected (came back unknown). Faces as rubid sees them: enrolment as EnrollPerson takes "
        "them (ORL: the crop, `is_face_crop`; Yale: normal, glasses, noglasses scenes, one face "
        "each), tests as AnalyzeFrame does (ORL crops centred on a grey canvas 3x their size, "
        "Yale scenes), the largest face of the tiny detector at 320. ORL: enrolment images 1-5, "
        "tests 6-10 of the enrolled and all 10 of the strangers; Yale: tests are the other 8 "
        "conditions of the enrolled and all 11 of the strangers.\n\n"
        "Subjects are split in two: the **tuning split** (ORL s1-s15 enrolled, s16-s20 "
        "strangers; Yale subjects 1-5 enrolled, 6-7 strangers) chooses each pipeline's "
        "calibration; the **report split** (ORL s21-s35 enrolled, s36-s40 strangers; Yale 8-13 "
        "enrolled, 14-15 strangers) only measures it. Calibration (identity.h): g = 95% quantile "
        "of the held-out genuine distances of the enrolment data, i = 5% quantile of its "
        "held-out impostor distances (each enrolment image against the nearest other enrolled "
        "person); threshold = g + a (i - g). a = 0 is the old rule; a is tuned over 0, 0.05, "
        "..., 1 for the largest margin to the goal, min over both datasets of min(strangers "
        "rejected - 90%, 5% - false rejections).\n\n";
  std::map<IdentityPipeline, double> tuned, margin;
  std::map<std::pair<IdentityPipeline, std::string>, Scores> report_scores;
  md << "### Tuning split: margin to the goal by a\n\n| pipeline | best a | ORL tune: strangers "
        "rejected / false rejections | Yale tune: strangers rejected / false rejections |\n"
        "|---|---|---|---|\n";
  for (IdentityPipeline p : pipelines) {
    std::vector<Scores> tune;
    for (const Dataset& d : datasets) tune.push_back(Score(p, *d.imgs, d.tune));
    double best = -1e9, best_a = 0;
    for (double a : grid) {
      double m = 1e9;
      for (const Scores& s : tune) m = std::min(m, Margin(Calibrated(p, s, a)));
      if (m > best + 1e-9) best = m, best_a = a;
    }
    tuned[p] = best_a;
    margin[p] = best;
    const Operating o0 = Calibrated(p, tune[0], best_a), o1 = Calibrated(p, tune[1], best_a);
    md << absl::StrFormat("| %s | %.2f | %s / %s | %s / %s |\n", IdentityPipelineName(p), best_a,
                          Pct(o0.strangers_rejected), Pct(o0.false_reject),
                          Pct(o1.strangers_rejected), Pct(o1.false_reject));
    std::printf("tuned %s: a = %.2f (margin %.3f); default in identity.h: %.2f\n",
                IdentityPipelineName(p), best_a, best, DefaultCalibration(p).toward_impostors);
    for (const Dataset& d : datasets) report_scores[{p, d.name}] = Score(p, *d.imgs, d.report);
  }
  IdentityPipeline winner = pipelines[0];
  for (IdentityPipeline p : pipelines) {
    if (margin[p] > margin[winner]) winner = p;
  }
  md << "\nWinner on the tuning split (largest margin): **" << IdentityPipelineName(winner)
     << "** with a = " << absl::StrFormat("%.2f", tuned[winner]) << " (margin "
     << absl::StrFormat("%+.1f", 100 * margin[winner]) << " points). Defaults in identity.h: ";
  for (IdentityPipeline p : pipelines) {
    md << IdentityPipelineName(p)
       << " a = " << absl::StrFormat("%.2f", DefaultCalibration(p).toward_impostors)
       << (std::abs(DefaultCalibration(p).toward_impostors - tuned[p]) < 1e-9 ? " (as tuned)"
                                                                              : " (NOT as tuned)")
       << (p == pipelines.back() ? "; " : ", ");
  }
  md << "default pipeline (PipelineConfig, faces.identity): "
     << IdentityPipelineName(PipelineConfig{}.identity) << ".\n";
  md << "\n### Report split\n\n| dataset | pipeline | a | threshold | strangers rejected | "
        "falsely rejected | misnamed | goal |\n|---|---|---|---|---|---|---|---|\n";
  for (const Dataset& d : datasets) {
    std::vector<std::pair<std::string, std::vector<std::array<double, 2>>>> curves;
    std::vector<std::vector<std::array<double, 2>>> points;
    for (IdentityPipeline p : pipelines) {
      const Scores& s = report_scores[{p, d.name}];
      std::vector<std::array<double, 2>> pts;
      for (double a : {0.0, tuned[p]}) {
        const Operating o = Calibrated(p, s, a);
        md << absl::StrFormat("| %s | %s | %.2f | %.3f | %s of %zu | %s of %zu | %s | %s |\n",
                              d.name, IdentityPipelineName(p), a, o.threshold,
                              Pct(o.strangers_rejected), s.strangers.size(), Pct(o.false_reject),
                              s.genuine.size(), Pct(o.misnamed), Margin(o) >= 0 ? "met" : "missed");
        pts.push_back({1.0 - o.strangers_rejected, 1.0 - o.false_reject - o.misnamed});
      }
      curves.push_back({IdentityPipelineName(p), Roc(s)});
      points.push_back(pts);
    }
    const Scores& any = report_scores[{IdentityPipeline::kFused, d.name}];
    md << absl::StrFormat(
        "| %s | (faces not found: %d enrolled-person tests, %d stranger images; %d people "
        "enrolled with %d images) | | | | | | |\n",
        d.name, any.genuine_no_face, any.strangers_no_face, any.enrolled, any.enrol_features);
    std::string lower = d.name;
    std::transform(lower.begin(), lower.end(), lower.begin(), ::tolower);
    const fs::path png =
        fs::path(out).parent_path() / "img" / ("faces-openset-" + lower + "-roc.png");
    PlotRoc(d.name + " report split: ROC of each pipeline", curves, points, png);
  }
  md << "\nROC (report split; TAR = accepted and named right, FAR = strangers accepted; circle "
        "= a 0, square = tuned a):\n\n![ORL open-set ROC](img/faces-openset-orl-roc.png)\n"
        "![Yale open-set ROC](img/faces-openset-yale-roc.png)\n";
  md << absl::StrFormat(
      "\nTotal time %.0f s (one thread; load average %.1f at the start, %.1f at the end, on 2 "
      "cores).\n",
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), load_start,
      LoadAverage());

  // ---- age -----------------------------------------------------------------------------
  std::ostringstream age;
  age << "## Age estimate (rubi-faces-openset)\n\nCommand: as for the open set above. face-api's "
         "age/gender net (native, models/faces/age_gender_net.h) on the largest face of every "
         "test input of the open-set section (ORL crops on a grey canvas, Yale scenes), the "
         "expression net's crop. Every person in ORL and Yale is an adult, so the only error "
         "measurable here is an adult taken for a child (estimated < 18). **No children's data "
         "was available, so how often a child is taken for an adult (the error that would let "
         "a child's joy out of the analytics) is not measured.**\n\n"
         "| dataset | faces | estimated >= 18 | median age | 5% quantile | youngest |\n"
         "|---|---|---|---|---|---|\n";
  for (const Dataset& d : datasets) {
    std::vector<float> ages;
    for (const Image& im : *d.imgs) {
      if (im.age) ages.push_back(im.age->age_years);
    }
    std::sort(ages.begin(), ages.end());
    const auto adult = std::count_if(ages.begin(), ages.end(), [](float a) { return a >= 18; });
    age << absl::StrFormat("| %s | %zu of %zu images | %d (%s) | %.1f | %.1f | %.1f |\n", d.name,
                           ages.size(), d.imgs->size(), static_cast<int>(adult),
                           Pct(static_cast<double>(adult) / std::max<size_t>(ages.size(), 1)),
                           ages[ages.size() / 2], ages[ages.size() / 20], ages.front());
    std::printf("age %s: %d of %zu >= 18\n", d.name.c_str(), static_cast<int>(adult), ages.size());
  }
  std::sort(age_ms.begin(), age_ms.end());
  std::sort(landmark_ms.begin(), landmark_ms.end());
  if (!age_ms.empty()) {
    age << absl::StrFormat(
        "\nCost per face (median over the %zu one-face test frames above, one thread, "
        "xnnpack, the machine shared with other builds at the load stated in the open-set "
        "section): age/gender net %.2f ms, landmark net "
        "%.2f ms (the expression net has the landmark net's architecture and input size).\n",
        age_ms.size(), age_ms[age_ms.size() / 2], landmark_ms[landmark_ms.size() / 2]);
  }
  if (!rubi::faces::tools::WriteResultsSection(out, "openset", md.str()) ||
      !rubi::faces::tools::WriteResultsSection(out, "age", age.str())) {
    std::fprintf(stderr, "cannot write %s\n", out.c_str());
    return 1;
  }
  std::printf("wrote %s\n", out.c_str());
  return 0;
}
