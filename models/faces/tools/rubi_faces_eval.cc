// rubi-faces-eval: the face pipeline's accuracy on ORL and Yale (issue 3, item 8), written into
// docs/faces-results.md (section "eval") with the exact command, plus the ROC plot in docs/img/.
//   rubi-faces-eval --shared ../shared --faceapi var/models/face-api --out docs/faces-results.md
// Protocols are stated in the output next to each number.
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
  std::string person;
  std::string tag;  // ORL: "1".."10"; Yale: the condition
  cv::Mat pixels;
};

struct Scored {
  float distance;
  bool correct;  // nearest person is the right one (genuine tests only)
};

std::vector<Image> LoadOrl(const fs::path& dir) {
  std::vector<Image> out;
  for (int s = 1; s <= 40; ++s) {
    for (int i = 1; i <= 10; ++i) {
      const fs::path p = dir / ("s" + std::to_string(s)) / (std::to_string(i) + ".pgm");
      cv::Mat m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
      if (m.empty()) return {};
      out.push_back({"s" + std::to_string(s), std::to_string(i), m});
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
    if (a == std::string::npos || b <= a) continue;
    cv::Mat m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
    if (!m.empty()) out.push_back({name.substr(0, a), name.substr(a + 1, b - a - 1), m});
  }
  return out;
}

double Auc(const std::vector<float>& pos, const std::vector<float>& neg) {
  double wins = 0;
  for (float p : pos) {
    for (float n : neg) wins += p > n ? 1.0 : (p == n ? 0.5 : 0.0);
  }
  return pos.empty() || neg.empty() ? NAN : wins / (pos.size() * neg.size());
}

double Mean(const std::vector<float>& v) {
  double s = 0;
  for (float x : v) s += x;
  return v.empty() ? NAN : s / v.size();
}

PipelineConfig BaseConfig(const fs::path& faceapi, const fs::path& yunet, IdentityPipeline id) {
  PipelineConfig c;
  c.detector.faceapi_dir = faceapi;
  c.detector.yunet_model = yunet;
  c.detector.kind = BestAvailableDetector(c.detector);
  c.identity = id;
  c.workers = 1;
  return c;
}

// Features of every image as a pre-cropped face (ORL).
std::vector<std::vector<float>> CropFeatures(FacePipeline& p, const std::vector<Image>& imgs) {
  std::vector<std::vector<float>> f;
  for (const Image& im : imgs) {
    auto r = p.EnrollmentFeature(im.pixels, true);
    f.push_back(r.ok() ? *r : std::vector<float>());
  }
  return f;
}

struct ClosedSet {
  double accuracy = 0;
  int tested = 0;
};

// Train on images whose tag is in `enrol` of the people in `people`; test the others.
ClosedSet ClosedSetAccuracy(IdentityPipeline id, const std::vector<Image>& imgs,
                            const std::vector<std::vector<float>>& feats,
                            const std::function<bool(const Image&)>& is_enrol) {
  std::vector<LabelledFeature> train;
  for (size_t i = 0; i < imgs.size(); ++i) {
    if (is_enrol(imgs[i]) && !feats[i].empty()) train.push_back({imgs[i].person, feats[i]});
  }
  IdentityTrainOptions o;
  o.threshold_override = std::numeric_limits<float>::infinity();
  auto clf = TrainIdentityClassifier(id, train, o);
  ClosedSet r;
  if (!clf.ok()) return r;
  int right = 0;
  for (size_t i = 0; i < imgs.size(); ++i) {
    if (is_enrol(imgs[i])) continue;
    ++r.tested;
    if (!feats[i].empty() && (*clf)->Classify(feats[i]).person_id == imgs[i].person) ++right;
  }
  r.accuracy = r.tested ? 100.0 * right / r.tested : 0;
  return r;
}

struct OpenSet {
  float threshold = 0;
  double tar = 0, accept_enrolled = 0, reject_strangers = 0;
  std::vector<Scored> genuine;   // enrolled people's test images
  std::vector<float> strangers;  // distances of strangers' images
};

OpenSet OpenSetOrl(IdentityPipeline id, const std::vector<Image>& imgs,
                   const std::vector<std::vector<float>>& feats) {
  const auto person_no = [](const Image& im) { return std::stoi(im.person.substr(1)); };
  std::vector<LabelledFeature> train;
  for (size_t i = 0; i < imgs.size(); ++i) {
    if (person_no(imgs[i]) <= 30 && std::stoi(imgs[i].tag) <= 5) {
      train.push_back({imgs[i].person, feats[i]});
    }
  }
  OpenSet r;
  auto clf = TrainIdentityClassifier(id, train);
  if (!clf.ok()) return r;
  r.threshold = (*clf)->threshold();
  int tp = 0, acc = 0, rej = 0, ng = 0, ns = 0;
  for (size_t i = 0; i < imgs.size(); ++i) {
    const bool enrolled = person_no(imgs[i]) <= 30;
    if (enrolled && std::stoi(imgs[i].tag) <= 5) continue;
    const IdentityResult res = (*clf)->Classify(feats[i]);
    if (enrolled) {
      ++ng;
      acc += res.known;
      tp += res.known && res.person_id == imgs[i].person;
      r.genuine.push_back({res.distance, false});
    } else {
      ++ns;
      rej += !res.known;
      r.strangers.push_back(res.distance);
    }
  }
  // Correctness of the nearest person for the ROC: a closed-set classifier on the same data.
  IdentityTrainOptions inf;
  inf.threshold_override = std::numeric_limits<float>::infinity();
  auto closed = TrainIdentityClassifier(id, train, inf);
  size_t g = 0;
  for (size_t i = 0; i < imgs.size() && closed.ok(); ++i) {
    if (person_no(imgs[i]) > 30 || std::stoi(imgs[i].tag) <= 5) continue;
    r.genuine[g++].correct = (*closed)->Classify(feats[i]).person_id == imgs[i].person;
  }
  r.tar = 100.0 * tp / std::max(ng, 1);
  r.accept_enrolled = 100.0 * acc / std::max(ng, 1);
  r.reject_strangers = 100.0 * rej / std::max(ns, 1);
  return r;
}

// (threshold, TAR, FAR): TAR counts enrolled test images accepted *and* named right.
std::vector<std::array<double, 3>> Roc(const OpenSet& o) {
  std::vector<float> ts;
  for (const auto& s : o.genuine) ts.push_back(s.distance);
  for (float d : o.strangers) ts.push_back(d);
  std::sort(ts.begin(), ts.end());
  std::vector<std::array<double, 3>> rows;
  for (float t : ts) {
    int tp = 0, fp = 0;
    for (const auto& s : o.genuine) tp += s.distance <= t && s.correct;
    for (float d : o.strangers) fp += d <= t;
    rows.push_back({t, static_cast<double>(tp) / o.genuine.size(),
                    static_cast<double>(fp) / o.strangers.size()});
  }
  return rows;
}

void PlotRoc(const std::map<std::string, std::vector<std::array<double, 3>>>& curves,
             const std::map<std::string, std::array<double, 2>>& chosen, const fs::path& png) {
  const int w = 520, h = 520, m = 60;
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  const auto pt = [&](double far, double tar) {
    return cv::Point(m + static_cast<int>(far * (w - 2 * m)),
                     h - m - static_cast<int>(tar * (h - 2 * m)));
  };
  cv::rectangle(img, pt(0, 0), pt(1, 1), cv::Scalar(0, 0, 0), 1);
  for (int i = 0; i <= 10; ++i) {
    cv::line(img, pt(i / 10.0, 0), pt(i / 10.0, 1), cv::Scalar(225, 225, 225), 1);
    cv::line(img, pt(0, i / 10.0), pt(1, i / 10.0), cv::Scalar(225, 225, 225), 1);
    cv::putText(img, absl::StrFormat("%.1f", i / 10.0), pt(i / 10.0, 0) + cv::Point(-10, 18),
                cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(0, 0, 0));
    cv::putText(img, absl::StrFormat("%.1f", i / 10.0), pt(0, i / 10.0) + cv::Point(-30, 4),
                cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(0, 0, 0));
  }
  const cv::Scalar colours[] = {cv::Scalar(200, 60, 0), cv::Scalar(0, 90, 220)};
  int k = 0;
  for (const auto& [name, rows] : curves) {
    const cv::Scalar c = colours[k % 2];
    cv::Point prev = pt(0, 0);
    for (const auto& r : rows) {
      const cv::Point p = pt(r[2], r[1]);
      cv::line(img, prev, p, c, 2, cv::LINE_AA);
      prev = p;
    }
    if (auto it = chosen.find(name); it != chosen.end()) {
      cv::circle(img, pt(it->second[1], it->second[0]), 6, c, 2, cv::LINE_AA);
    }
    cv::putText(img, name, cv::Point(w - m - 150, h - m - 40 - 20 * k), cv::FONT_HERSHEY_SIMPLEX,
                0.5, c, 1, cv::LINE_AA);
    ++k;
  }
  cv::putText(img, "ORL open set: 30 enrolled, 10 strangers", cv::Point(m, 30),
              cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, "FAR (strangers accepted)", cv::Point(w / 2 - 90, h - 18),
              cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, "TAR", cv::Point(8, h / 2), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0),
              1, cv::LINE_AA);
  cv::putText(img, "circle = calibrated threshold", cv::Point(w - m - 230, h - m - 10),
              cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(80, 80, 80), 1, cv::LINE_AA);
  std::error_code ec;
  fs::create_directories(png.parent_path(), ec);
  cv::imwrite(png.string(), img);
}

bool EvaluateYale(const std::vector<Image>& yale, const fs::path& faceapi, const fs::path& yunet,
                  std::ostringstream& md) {
  // ---- detection rate per detector -------------------------------------------------------
  md << "\n### Yale: detection\n\n"
     << yale.size()
     << " images (320x243 grey scenes, one person each). `one face` = exactly one box "
        "(the right answer); `>= 1` = at least one. min_face_pixels 24, score threshold 0.5.\n\n"
        "| detector | one face | >= 1 face | median ms/image |\n|---|---|---|---|\n";
  struct Det {
    std::string name;
    DetectorKind kind;
    int tiny_size;
  };
  const std::vector<Det> dets = {{"haar (alt2)", DetectorKind::kHaar, 0},
                                 {"tiny 416", DetectorKind::kTinyFaceDetector, 416},
                                 {"tiny 320", DetectorKind::kTinyFaceDetector, 320},
                                 {"tiny 224", DetectorKind::kTinyFaceDetector, 224},
                                 {"ssd", DetectorKind::kSsdMobilenetV1, 0},
                                 {"yunet 2022mar", DetectorKind::kYuNet, 0}};
  for (const Det& d : dets) {
    DetectorConfig c;
    c.kind = d.kind;
    c.faceapi_dir = faceapi;
    c.yunet_model = yunet;
    if (d.tiny_size) c.tiny_input_size = d.tiny_size;
    auto det = MakeFaceDetector(c);
    if (!det.ok()) {
      md << "| " << d.name << " | unavailable: " << det.status().message() << " | | |\n";
      continue;
    }
    int one = 0, any = 0;
    std::vector<double> ms;
    for (const Image& im : yale) {
      const auto t0 = std::chrono::steady_clock::now();
      auto r = (*det)->Detect(im.pixels);
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      if (!r.ok()) continue;
      one += r->size() == 1;
      any += !r->empty();
    }
    std::sort(ms.begin(), ms.end());
    md << absl::StrFormat("| %s | %d/%zu (%.1f%%) | %d/%zu (%.1f%%) | %.1f |\n", d.name, one,
                          yale.size(), 100.0 * one / yale.size(), any, yale.size(),
                          100.0 * any / yale.size(), ms[ms.size() / 2]);
    std::printf("Yale detect %-14s one %d any %d\n", d.name.c_str(), one, any);
    std::fflush(stdout);
  }

  // ---- identity across conditions and joy -------------------------------------------------
  const std::vector<std::string> enrol = {"normal", "glasses", "noglasses"};
  const auto is_enrol = [&](const Image& im) {
    return std::find(enrol.begin(), enrol.end(), im.tag) != enrol.end();
  };
  std::map<std::string, std::map<std::string, std::pair<int, int>>> per_condition;  // pipe->cond
  std::vector<float> joy_happy, joy_normal;
  std::string det_name;
  int enrol_failures[2] = {0, 0};
  for (IdentityPipeline id : {IdentityPipeline::kClassic, IdentityPipeline::kDeep}) {
    PipelineConfig c = BaseConfig(faceapi, yunet, id);
    det_name = DetectorName(c.detector.kind);
    auto p = FacePipeline::Create(c);
    if (!p.ok()) {
      std::fprintf(stderr, "%s\n", p.status().ToString().c_str());
      return false;
    }
    std::vector<LabelledFeature> train;
    for (const Image& im : yale) {
      if (!is_enrol(im)) continue;
      auto f = (*p)->EnrollmentFeature(im.pixels, false);
      if (f.ok()) {
        train.push_back({im.person, *f});
      } else {
        ++enrol_failures[id == IdentityPipeline::kDeep];
      }
    }
    IdentityTrainOptions o;
    o.threshold_override = std::numeric_limits<float>::infinity();
    auto clf = TrainIdentityClassifier(id, train, o);
    if (!clf.ok()) return false;
    for (const Image& im : yale) {
      if (is_enrol(im)) continue;
      auto r = (*p)->Analyze(im.pixels, clf->get());
      auto& cell = per_condition[IdentityPipelineName(id)][im.tag];
      ++cell.second;
      if (r.ok() && !r->faces.empty()) {
        const AnalyzedFace& f = r->faces[0];  // largest
        cell.first += f.identity && f.identity->person_id == im.person;
        if (id == IdentityPipeline::kDeep && im.tag == "happy")
          joy_happy.push_back(f.expressions.joy);
      }
    }
    if (id == IdentityPipeline::kDeep) {
      for (const Image& im : yale) {
        if (im.tag != "normal") continue;
        auto r = (*p)->Analyze(im.pixels, nullptr);
        if (r.ok() && !r->faces.empty()) joy_normal.push_back(r->faces[0].expressions.joy);
      }
    }
  }
  md << "\n### Yale: identity across conditions\n\nProtocol: enrol each of the 15 people with "
        "their `normal`, `glasses` and `noglasses` images (through the "
     << det_name << " detector, exactly one face required; enrolment images refused: classic "
     << enrol_failures[0] << ", deep " << enrol_failures[1]
     << "); test every other condition on the largest detected face; a missed face counts as "
        "wrong. Closed set (no rejection). Note: subject04.sad is a copy of subject04.normal "
        "(Yale readme).\n\n| condition | classic | deep |\n|---|---|---|\n";
  std::pair<int, int> total[2] = {{0, 0}, {0, 0}};
  for (const auto& [cond, cell] : per_condition["deep"]) {
    const auto cl = per_condition["classic"][cond];
    md << absl::StrFormat("| %s | %d/%d | %d/%d |\n", cond, cl.first, cl.second, cell.first,
                          cell.second);
    total[0].first += cl.first, total[0].second += cl.second;
    total[1].first += cell.first, total[1].second += cell.second;
  }
  md << absl::StrFormat("| **all** | %.1f%% | %.1f%% |\n",
                        100.0 * total[0].first / std::max(total[0].second, 1),
                        100.0 * total[1].first / std::max(total[1].second, 1));
  const double auc = Auc(joy_happy, joy_normal);
  int happy_95 = 0, normal_95 = 0;
  for (float j : joy_happy) happy_95 += j > 0.95f;
  for (float j : joy_normal) normal_95 += j > 0.95f;
  md << "\n### Yale: joy, happy vs normal\n\nJoy channel (face-api expression net, `happy`) of the "
        "largest face, "
     << det_name << " detector.\n\n| | happy | normal |\n|---|---|---|\n"
     << absl::StrFormat("| images with a face | %zu | %zu |\n", joy_happy.size(), joy_normal.size())
     << absl::StrFormat("| mean joy | %.3f | %.3f |\n", Mean(joy_happy), Mean(joy_normal))
     << absl::StrFormat("| joy > 0.95 (the thesis' count) | %d | %d |\n", happy_95, normal_95)
     << absl::StrFormat("\nAUC (joy ranks a happy image above a normal one): **%.3f**.\n", auc);
  std::printf("Yale joy AUC %.3f (mean %.3f vs %.3f)\n", auc, Mean(joy_happy), Mean(joy_normal));
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Evaluate the face pipeline on ORL and Yale; write docs/faces-results.md");
  std::string shared = "../shared", faceapi = "var/models/face-api", out = "docs/faces-results.md";
  std::string yunet;
  int threads = 1;
  bool skip_yale = false;
  app.add_option("--shared", shared, "the shared folder with data/faces/{orl,yale}");
  app.add_option("--faceapi", faceapi, "face-api weights (scripts/fetch-face-models.sh)");
  app.add_option("--yunet", yunet, "YuNet ONNX (default: <shared>/models/yunet/...2022mar.onnx)");
  app.add_option("--out", out, "Markdown file to write the 'eval' section into");
  app.add_option("--threads", threads, "cv::setNumThreads")->check(CLI::Range(1, 64));
  app.add_flag("--skip-yale", skip_yale, "ORL only");
  CLI11_PARSE(app, argc, argv);
  cv::setNumThreads(threads);
  if (yunet.empty()) yunet = (fs::path(shared) / "models/yunet/face_detection_yunet_2022mar.onnx");
  std::string command = "rubi-faces-eval";
  for (int i = 1; i < argc; ++i) command += std::string(" ") + argv[i];
  const auto t_start = std::chrono::steady_clock::now();

  const std::vector<Image> orl = LoadOrl(fs::path(shared) / "data/faces/orl");
  if (orl.empty()) {
    std::fprintf(stderr, "ORL not found under %s/data/faces/orl\n", shared.c_str());
    return 1;
  }
  std::ostringstream md;
  md << "## Accuracy (rubi-faces-eval)\n\nCommand (from the repo root, build dir on PATH):\n\n```\n"
     << command << "\n```\n\n";

  // ---- ORL closed set -------------------------------------------------------------------
  struct Variant {
    std::string name;
    IdentityPipeline id;
    DeepFaceCrop crop;
  };
  const std::vector<Variant> variants = {
      {"classic (LBP pyramid + PCA + LR)", IdentityPipeline::kClassic, DeepFaceCrop::kPackageBox},
      {"deep, package box crop", IdentityPipeline::kDeep, DeepFaceCrop::kPackageBox},
      {"deep, similarity-aligned crop", IdentityPipeline::kDeep, DeepFaceCrop::kSimilarity}};
  std::map<std::string, std::vector<std::vector<float>>> feats;
  md << "### ORL closed set\n\nProtocol: all 40 people, images 1-5 enrol, 6-10 test (200 tests). "
        "Each ORL image is a pre-cropped face, so it is its own face box (`is_face_crop`): 68 "
        "landmarks on the whole image, a second landmark pass on that estimate's box grown by "
        "40%, then the pipeline's crop. Nearest class, no rejection.\n\n"
        "| pipeline | accuracy |\n|---|---|\n";
  for (const Variant& v : variants) {
    PipelineConfig c = BaseConfig(faceapi, yunet, v.id);
    c.deep_crop = v.crop;
    c.expressions = false;
    auto p = FacePipeline::Create(c);
    if (!p.ok()) {
      std::fprintf(stderr, "%s\n", p.status().ToString().c_str());
      return 1;
    }
    feats[v.name] = CropFeatures(**p, orl);
    const ClosedSet r = ClosedSetAccuracy(v.id, orl, feats[v.name],
                                          [](const Image& im) { return std::stoi(im.tag) <= 5; });
    md << absl::StrFormat("| %s | %.1f%% (%d tests) |\n", v.name, r.accuracy, r.tested);
    std::printf("ORL closed %-36s %.1f%%\n", v.name.c_str(), r.accuracy);
    std::fflush(stdout);
  }

  // ---- ORL open set ---------------------------------------------------------------------
  md << "\n### ORL open set\n\nProtocol: s1-s30 enrolled with images 1-5 (150 features); tests: "
        "their images 6-10 (150 genuine) and all 10 images of s31-s40 (100 strangers). Threshold "
        "calibrated on the enrolment data only (95% quantile of the held-out genuine distances, "
        "docs/faces.md). TAR = genuine tests accepted *and* named right; FAR = strangers "
        "accepted.\n\n| pipeline | threshold | TAR | enrolled accepted | strangers rejected |\n"
        "|---|---|---|---|---|\n";
  std::map<std::string, std::vector<std::array<double, 3>>> curves;
  std::map<std::string, std::array<double, 2>> chosen;
  std::ostringstream roc_md;
  for (const Variant& v : {variants[0], variants[1]}) {
    const std::string short_name = v.id == IdentityPipeline::kClassic ? "classic" : "deep";
    const OpenSet o = OpenSetOrl(v.id, orl, feats[v.name]);
    md << absl::StrFormat("| %s | %.3f | %.1f%% | %.1f%% | %.1f%% |\n", short_name, o.threshold,
                          o.tar, o.accept_enrolled, o.reject_strangers);
    std::printf("ORL open %s: t=%.3f TAR %.1f%% strangers rejected %.1f%%\n", short_name.c_str(),
                o.threshold, o.tar, o.reject_strangers);
    const auto rows = Roc(o);
    curves[short_name] = rows;
    chosen[short_name] = {o.tar / 100.0, 1.0 - o.reject_strangers / 100.0};
    const size_t step = std::max<size_t>(1, rows.size() / 12);
    roc_md << "\n"
           << short_name << " ROC (every " << step << "th of the " << rows.size()
           << " operating points, and the last):\n\n| threshold | TAR | FAR |\n|---|---|---|\n";
    for (size_t i = 0; i < rows.size(); i += step) {
      roc_md << absl::StrFormat("| %.3f | %.3f | %.3f |\n", rows[i][0], rows[i][1], rows[i][2]);
    }
    roc_md << absl::StrFormat("| %.3f | %.3f | %.3f |\n", rows.back()[0], rows.back()[1],
                              rows.back()[2]);
  }
  const fs::path png = fs::path(out).parent_path() / "img" / "faces-orl-roc.png";
  PlotRoc(curves, chosen, png);
  md << roc_md.str() << "\n![ORL open-set ROC](img/faces-orl-roc.png)\n";

  if (!skip_yale) {
    const std::vector<Image> yale = LoadYale(fs::path(shared) / "data/faces/yale/png");
    if (yale.empty()) {
      md << "\nYale not found under " << shared << "/data/faces/yale/png: skipped.\n";
    } else if (!EvaluateYale(yale, faceapi, yunet, md)) {
      return 1;
    }
  }
  md << absl::StrFormat(
      "\nTotal evaluation time %.0f s (%d OpenCV thread(s)).\n",
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count(), threads);
  if (!rubi::faces::tools::WriteResultsSection(out, "eval", md.str())) {
    std::fprintf(stderr, "cannot write %s\n", out.c_str());
    return 1;
  }
  std::printf("wrote %s and %s\n", out.c_str(), png.string().c_str());
  return 0;
}
