// End-to-end agreement of rubi's face pipeline (FacePipeline::Analyze, as rubid runs it) with
// face-api's own full pipeline in Node: detectAllFaces(frame, TinyFaceDetectorOptions({inputSize:
// 320, scoreThreshold: 0.5})).withFaceLandmarks().withFaceDescriptors().withFaceExpressions()
// with @vladmandic/face-api 1.7.15 on the tfjs CPU backend (tests/node/end_to_end.mjs), on whole
// frames: face-api's demo photos, ORL crops padded onto a canvas, Yale photos, and multi-face
// grids composed here. Both sides read the same 8-bit RGB bytes (no image decoder in between),
// and every face must agree: box within 1e-3 px, every landmark within 0.05 px, every descriptor
// component and expression probability within 1e-3. faceapi_agreement_test compares each net on
// identical input floats; this test holds the crop arithmetic between the stages (detection box
// -> landmark crop -> aligned boxes -> expression and recognition crops, docs/faces.md).
//
// Needs (each missing piece skips with a message saying what to do): the face-api weights and
// demo photos (scripts/fetch-face-models.sh), ORL/Yale under ${RUBI_SHARED_DIR}/data/faces, node
// on PATH and the npm packages of tests/node (installed into <cwd>/faceapi-node as by
// faceapi_agreement_test; RUBI_FACEAPI_NODE_DIR may point at a ready copy).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "models/faces/face_geometry.h"
#include "models/faces/pipeline.h"
#include "models/faces/tools/bench_frames.h"
#include "nlohmann/json.hpp"

namespace rubi::faces {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr double kBoxTolPx = 1e-3;
constexpr double kLandmarkTolPx = 0.05;
constexpr double kDescriptorTol = 1e-3;
constexpr double kExpressionTol = 1e-3;

const fs::path kRepo = fs::path(__FILE__).parent_path().parent_path().parent_path();

fs::path EnvOr(const char* name, const fs::path& fallback) {
  const char* v = std::getenv(name);
  return v && *v ? fs::path(v) : fallback;
}

struct Frame {
  std::string id;
  cv::Mat bgr;
};

// One face of each side, flattened.
struct Face {
  double score = 0;
  cv::Rect2d box;
  std::vector<double> landmarks, descriptor, expressions;
  cv::Rect2d aligned_box, dlib_box;  // the expression and recognition crops before clipping
};

struct Suite {
  std::string skip;     // non-empty: a prerequisite is missing (the test skips)
  std::string failure;  // non-empty: a side failed (the test fails)
  fs::path model_dir;
  std::vector<Frame> frames;
  std::map<std::string, std::vector<Face>> theirs, ours;
  std::string backend;
};

void AddFrame(Suite& s, const std::string& id, const cv::Mat& img) {
  if (img.empty()) return;
  cv::Mat bgr;
  if (img.channels() == 1) {
    cv::cvtColor(img, bgr, cv::COLOR_GRAY2BGR);
  } else {
    bgr = img;
  }
  s.frames.push_back({id, bgr});
}

// Frames from what this machine has: every source is optional. 9 frames, 18 faces: face-api on
// tfjs's CPU backend needs about 3 s per face on one core, so the set is kept small but covers
// several faces per frame, grey and colour, and a face cut by the frame's left border.
void BuildFrames(Suite& s, const fs::path& demo, const fs::path& shared) {
  for (const char* name : {"sample1.jpg", "sample4.jpg"}) {  // 2 and 3 faces, 1 - 2 Mpx
    AddFrame(s, std::string("demo/") + name, cv::imread((demo / name).string(), cv::IMREAD_COLOR));
  }
  const fs::path yale = shared / "data/faces/yale/png";
  for (const char* n : {"subject01.normal", "subject07.surprised", "subject14.sad"}) {
    AddFrame(s, std::string("yale/") + n,
             cv::imread((yale / (std::string(n) + ".png")).string(), cv::IMREAD_COLOR));
  }
  // ORL crops (92x112, a tight face) padded onto a canvas: the detector then sees a whole face,
  // at odd offsets so the box coordinates are not aligned with any grid.
  const fs::path orl = shared / "data/faces/orl";
  for (int p : {1, 4, 7}) {
    cv::Mat crop =
        cv::imread((orl / ("s" + std::to_string(p)) / "3.pgm").string(), cv::IMREAD_GRAYSCALE);
    if (crop.empty()) continue;
    cv::Mat canvas(240, 200 + 7 * p, CV_8UC1, cv::Scalar(90 + 10 * p));
    crop.copyTo(canvas(cv::Rect(40 + 5 * p, 50 + 3 * p, crop.cols, crop.rows)));
    AddFrame(s, "orl/s" + std::to_string(p), canvas);
  }
  // Multi-face grids: the benchmark's 640x480 frame of three Yale scenes, and a row of four ORL
  // crops scaled up 2x, the first against the left border (its detection box starts at x < 0).
  AddFrame(s, "bench/3", tools::BenchFrame(yale, 3));
  cv::Mat row(260, 4 * 190 + 13, CV_8UC1, cv::Scalar(100));
  for (int i = 0; i < 4; ++i) {
    cv::Mat crop =
        cv::imread((orl / ("s" + std::to_string(10 + i)) / "1.pgm").string(), cv::IMREAD_GRAYSCALE);
    if (crop.empty()) return;
    cv::Mat big;
    cv::resize(crop, big, cv::Size(184, 224), 0, 0, cv::INTER_LINEAR);
    big.copyTo(row(cv::Rect(i * 190 + (i == 0 ? 0 : 9), 18 + 3 * i, big.cols, big.rows)));
  }
  AddFrame(s, "grid/orl4", row);
}

Face FromJson(const json& j) {
  Face f;
  f.score = j["score"].get<double>();
  auto rect = [](const json& a) {
    return cv::Rect2d(a[0].get<double>(), a[1].get<double>(), a[2].get<double>(),
                      a[3].get<double>());
  };
  f.box = rect(j["box"]);
  f.aligned_box = rect(j["aligned_box"]);
  f.dlib_box = rect(j["dlib_box"]);
  f.landmarks = j["landmarks"].get<std::vector<double>>();
  f.descriptor = j["descriptor"].get<std::vector<double>>();
  f.expressions = j["expressions"].get<std::vector<double>>();
  return f;
}

Face FromOurs(const AnalyzedFace& a) {
  Face f;
  f.score = a.detection.score;
  f.box = cv::Rect2d(a.detection.box);
  for (const cv::Point2f& p : a.landmarks) {
    f.landmarks.push_back(p.x);
    f.landmarks.push_back(p.y);
  }
  f.descriptor.assign(a.feature.begin(), a.feature.end());
  const Expressions& e = a.expressions;  // the net's label order, as end_to_end.mjs writes it
  f.expressions = {e.neutral, e.joy, e.sadness, e.anger, e.fear, e.disgust, e.surprise};
  if (!a.landmarks.empty()) {
    f.aligned_box = cv::Rect2d(MinBboxAlignBox(a.landmarks));
    f.dlib_box = cv::Rect2d(DlibAlignBox(a.landmarks));
  }
  return f;
}

Suite BuildSuite() {
  Suite s;
  s.model_dir = EnvOr("RUBI_MODELS", kRepo / "var" / "models") / "face-api";
  if (!fs::exists(s.model_dir / "face_recognition_model-weights_manifest.json")) {
    s.skip = "face-api weights not found in " + s.model_dir.string() +
             " - run scripts/fetch-face-models.sh (or set RUBI_MODELS)";
    return s;
  }
  if (std::system("node --version > /dev/null 2>&1") != 0) {
    s.skip = "node is not on PATH - install nodejs to run face-api's pipeline";
    return s;
  }
  const fs::path shared = EnvOr("RUBI_SHARED_DIR", RUBI_SHARED_DIR);
  BuildFrames(s, s.model_dir.parent_path() / "face-api-demo", shared);
  if (s.frames.empty()) {
    s.skip = "no frames: neither the face-api demo photos (scripts/fetch-face-models.sh) nor " +
             (shared / "data/faces").string() + " (set RUBI_SHARED_DIR) exist";
    return s;
  }

  const fs::path node_dir = EnvOr("RUBI_FACEAPI_NODE_DIR", fs::current_path() / "faceapi-node");
  fs::create_directories(node_dir);
  const std::string src = (kRepo / "tests/node").string();
  const std::string install = "cd '" + node_dir.string() + "' && flock .install.lock sh -c 'cp " +
                              src + "/package.json " + src + "/package-lock.json " + src +
                              "/end_to_end.mjs . && (test -d node_modules/@vladmandic/face-api" +
                              " || npm ci --no-audit --no-fund --loglevel=error > npm-ci.log " +
                              "2>&1)'";
  if (std::system(install.c_str()) != 0) {
    s.skip = "installing the Node reference failed in " + node_dir.string() +
             " (see npm-ci.log there; npm ci needs the npm registry or a warm cache once)";
    return s;
  }

  // face-api's side.
  const fs::path work = node_dir / ("e2e-" + std::to_string(::getpid()));
  fs::create_directories(work);
  json job = {{"model_dir", s.model_dir.string()},
              {"input_size", 320},
              {"score_threshold", 0.5},
              {"frames", json::array()}};
  for (size_t i = 0; i < s.frames.size(); ++i) {
    cv::Mat rgb;
    cv::cvtColor(s.frames[i].bgr, rgb, cv::COLOR_BGR2RGB);
    const fs::path raw = work / ("frame" + std::to_string(i) + ".rgb");
    std::ofstream(raw, std::ios::binary)
        .write(reinterpret_cast<const char*>(rgb.data),
               static_cast<std::streamsize>(rgb.total() * 3));
    job["frames"].push_back(
        {{"id", s.frames[i].id}, {"raw", raw.string()}, {"width", rgb.cols}, {"height", rgb.rows}});
  }
  std::ofstream(work / "job.json") << job.dump();
  const std::string run = "node '" + (node_dir / "end_to_end.mjs").string() + "' '" +
                          (work / "job.json").string() + "' '" + (work / "out.json").string() +
                          "' > '" + (work / "node.log").string() + "' 2>&1";
  if (std::system(run.c_str()) != 0) {
    s.failure = "end_to_end.mjs failed; see " + (work / "node.log").string();
    return s;
  }
  std::ifstream in(work / "out.json");
  const json out = json::parse(in, nullptr, false);
  if (out.is_discarded()) {
    s.failure = "unparsable " + (work / "out.json").string();
    return s;
  }
  s.backend = out["backend"].get<std::string>();
  for (const json& f : out["frames"]) {
    std::vector<Face>& faces = s.theirs[f["id"].get<std::string>()];
    for (const json& face : f["faces"]) faces.push_back(FromJson(face));
  }
  fs::remove_all(work);

  // rubi's side: the pipeline as rubid builds it, at face-api's detector options and with no
  // size floor or face cap (face-api has neither).
  PipelineConfig config;
  config.detector.kind = DetectorKind::kTinyFaceDetector;
  config.detector.faceapi_dir = s.model_dir;
  config.detector.tiny_input_size = 320;
  config.detector.score_threshold = 0.5f;
  config.detector.min_face_pixels = 1;
  config.identity = IdentityPipeline::kDeep;  // the feature is then face-api's descriptor
  config.max_faces = 64;
  config.workers = 1;
  auto pipeline = FacePipeline::Create(config);
  if (!pipeline.ok()) {
    s.failure = "cannot build the pipeline: " + pipeline.status().ToString();
    return s;
  }
  for (const Frame& f : s.frames) {
    auto r = (*pipeline)->Analyze(f.bgr, nullptr);
    if (!r.ok()) {
      s.failure = f.id + ": Analyze failed: " + r.status().ToString();
      return s;
    }
    std::vector<Face>& faces = s.ours[f.id];
    for (const AnalyzedFace& a : r->faces) faces.push_back(FromOurs(a));
  }
  return s;
}

Suite& GetSuite() {
  static Suite suite = BuildSuite();
  return suite;
}

double MaxAbsDiff(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return INFINITY;
  double m = 0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

double BoxDiff(const cv::Rect2d& a, const cv::Rect2d& b) {
  return std::max({std::abs(a.x - b.x), std::abs(a.y - b.y), std::abs(a.width - b.width),
                   std::abs(a.height - b.height)});
}

// Ours for each of theirs: the nearest box (both sides order faces differently).
const Face* Match(const Face& t, const std::vector<Face>& ours) {
  const Face* best = nullptr;
  for (const Face& o : ours) {
    if (best == nullptr || BoxDiff(o.box, t.box) < BoxDiff(best->box, t.box)) best = &o;
  }
  return best;
}

TEST(FaceApiEndToEnd, SameFacesSameOutputs) {
  Suite& s = GetSuite();
  if (!s.skip.empty()) GTEST_SKIP() << s.skip;
  ASSERT_TRUE(s.failure.empty()) << s.failure;
  double box = 0, score = 0, lm = 0, desc = 0, expr = 0, aligned = 0, dlib = 0;
  int faces = 0;
  std::vector<double> lm_per_face;
  for (const Frame& f : s.frames) {
    const std::vector<Face>& theirs = s.theirs[f.id];
    const std::vector<Face>& ours = s.ours[f.id];
    EXPECT_EQ(ours.size(), theirs.size()) << f.id << ": face counts differ";
    for (size_t i = 0; i < theirs.size(); ++i) {
      const Face& t = theirs[i];
      const Face* o = Match(t, ours);
      if (o == nullptr) continue;
      const std::string where = f.id + " face " + std::to_string(i);
      const double d_box = BoxDiff(o->box, t.box), d_lm = MaxAbsDiff(o->landmarks, t.landmarks);
      const double d_desc = MaxAbsDiff(o->descriptor, t.descriptor);
      const double d_expr = MaxAbsDiff(o->expressions, t.expressions);
      EXPECT_LE(d_box, kBoxTolPx) << where;
      EXPECT_LE(d_lm, kLandmarkTolPx) << where << " (expression crop ours " << o->aligned_box
                                      << " theirs " << t.aligned_box << ")";
      EXPECT_LE(d_desc, kDescriptorTol)
          << where << " (recognition crop ours " << o->dlib_box << " theirs " << t.dlib_box << ")";
      EXPECT_LE(d_expr, kExpressionTol) << where << " (expression crop ours " << o->aligned_box
                                        << " theirs " << t.aligned_box << ")";
      box = std::max(box, d_box);
      score = std::max(score, std::abs(o->score - t.score));
      lm = std::max(lm, d_lm);
      desc = std::max(desc, d_desc);
      expr = std::max(expr, d_expr);
      aligned = std::max(aligned, BoxDiff(o->aligned_box, t.aligned_box));
      dlib = std::max(dlib, BoxDiff(o->dlib_box, t.dlib_box));
      lm_per_face.push_back(d_lm);
      ++faces;
    }
  }
  std::sort(lm_per_face.begin(), lm_per_face.end());
  std::printf(
      "[ end to end ] %zu frames, %d faces (face-api on tfjs %s): max |diff| box %.3g px, score "
      "%.3g, landmarks %.3g px (median face %.3g), descriptor %.3g, expressions %.3g; "
      "expression crop box %.3g px, recognition crop box %.3g px\n",
      s.frames.size(), faces, s.backend.c_str(), box, score, lm,
      lm_per_face.empty() ? 0.0 : lm_per_face[lm_per_face.size() / 2], desc, expr, aligned, dlib);
  EXPECT_GT(faces, 0) << "no face found in any frame";
}

}  // namespace
}  // namespace rubi::faces
