// Numerical agreement of rubi's native face-api nets (models/faces) with the JS library itself:
// @vladmandic/face-api 1.7.15 on @tensorflow/tfjs-backend-wasm 4.22.0 in Node, run by
// tests/node/reference.mjs on the *same preprocessed input floats* (so the networks and the
// decoding are compared exactly), plus whole images through the detectors' BGR conveniences (which
// checks rubi's padding/resizing against the package's own).
//
// Needs (each missing piece skips with a message saying what to do):
// - the weights: scripts/fetch-face-models.sh (${RUBI_MODELS:-<repo>/var/models}/face-api);
// - input photos: the package demo photos (same script, .../face-api-demo) and/or ORL/Yale under
//   ${RUBI_SHARED_DIR}/data/faces;
// - node on PATH and the npm packages: the test copies tests/node into
//   <cwd>/faceapi-node and runs `npm ci` there when node_modules is absent (needs the npm registry
//   or a warm npm cache once); RUBI_FACEAPI_NODE_DIR may point at a ready copy instead.
// Each test runs the reference only for its own net (~1-10 s of Node per test).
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
#include <set>
#include <string>
#include <vector>

#include "models/faces/faceapi_nets.h"
#include "models/faces/preprocess.h"
#include "nlohmann/json.hpp"

namespace rubi::faces {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

// Tolerances. The two sides run the same float32 maths in a different order (OpenCV fuses and
// reorders convolutions; batch norm / scale layers are folded into conv weights here), so the
// differences are rounding-level. Measured here (wasm backend, 22 face inputs, 12 scenes): probs
// 6.6e-7, landmarks 2.7e-5 px, descriptor 4.5e-7, tiny grid 4.2e-5, SSD scores 1.4e-6 and boxes
// 4.2e-6, detection scores 1.2e-6. The limits leave 10-100x headroom for other CPUs/SIMD paths
// while still catching any real architecture error (those show up as > 1e-2).
constexpr double kProbabilityTol = 1e-5;  // expression softmax outputs, absolute
constexpr double kLandmarkTolPx = 0.01;   // landmark coordinates, pixels of the 112 px input
constexpr double kDescriptorTol = 1e-5;   // each of the 128 descriptor components, absolute
constexpr double kGridTol = 1e-3;         // tiny detector raw output (logits, |x| up to ~20)
constexpr double kSsdScoreTol = 1e-4;     // SSD per-anchor sigmoid scores, absolute
constexpr double kSsdBoxTol = 1e-4;       // SSD per-anchor decoded boxes, relative units
constexpr double kMatchIou = 0.99;        // a detection matches when IoU exceeds this ...
constexpr double kDetScoreTol = 1e-4;     // ... and the scores differ by less than this

const fs::path kRepo = fs::path(__FILE__).parent_path().parent_path().parent_path();

fs::path EnvOr(const char* name, const fs::path& fallback) {
  const char* v = std::getenv(name);
  return v && *v ? fs::path(v) : fallback;
}

struct Case {
  std::string id, net;
  cv::Mat input;      // CV_32FC3 RGB [0, 255]: square and preprocessed unless `full`
  bool full = false;  // a whole image; each side pads and resizes it itself (detectors only)
};

struct Suite {
  std::string skip;  // non-empty: why every test skips
  fs::path model_dir;
  std::vector<Case> cases;
  fs::path node_dir;
  std::set<std::string> ran;            // nets the reference has been run for
  std::map<std::string, json> results;  // by case id
};

void WriteRaw(const cv::Mat& m, const fs::path& path) {
  std::ofstream out(path, std::ios::binary);
  const cv::Mat dense = m.isContinuous() ? m : m.clone();
  out.write(reinterpret_cast<const char*>(dense.ptr<float>()),
            static_cast<std::streamsize>(dense.total() * dense.elemSize()));
}

std::vector<cv::Mat> Images(const fs::path& dir, const std::vector<std::string>& names) {
  std::vector<cv::Mat> out;
  for (const std::string& n : names) {
    cv::Mat img = cv::imread((dir / n).string(), cv::IMREAD_COLOR);
    if (!img.empty()) out.push_back(img);
  }
  return out;
}

void AddFaceCases(Suite& s, const std::string& id, const cv::Mat& crop) {
  s.cases.push_back({id + "/expr", "expression", *PrepareSquareInput(crop, 112, true)});
  s.cases.push_back({id + "/lm", "landmark68", *PrepareSquareInput(crop, 112, true)});
  s.cases.push_back({id + "/lmtiny", "landmark68tiny", *PrepareSquareInput(crop, 112, true)});
  s.cases.push_back({id + "/rec", "recognition", *PrepareSquareInput(crop, 150, true)});
}

Suite BuildSuite() {
  Suite s;
  s.model_dir = EnvOr("RUBI_MODELS", kRepo / "var" / "models") / "face-api";
  if (!fs::exists(s.model_dir / "face_expression_model-weights_manifest.json")) {
    s.skip = "face-api weights not found in " + s.model_dir.string() +
             " - run scripts/fetch-face-models.sh (or set RUBI_MODELS)";
    return s;
  }
  if (std::system("node --version > /dev/null 2>&1") != 0) {
    s.skip = "node is not on PATH - install nodejs to run the face-api reference";
    return s;
  }
  auto ssd = SsdMobilenetV1::Create(s.model_dir);
  if (!ssd.ok()) {
    s.skip = "cannot build SSD: " + ssd.status().ToString();
    return s;
  }
  const fs::path demo = s.model_dir.parent_path() / "face-api-demo";
  const fs::path shared = EnvOr("RUBI_SHARED_DIR", RUBI_SHARED_DIR);
  std::vector<cv::Mat> scenes =
      Images(demo, {"sample1.jpg", "sample2.jpg", "sample3.jpg", "sample4.jpg"});
  for (const cv::Mat& m :
       Images(shared / "data/faces/yale/png", {"subject02.happy.png", "subject05.normal.png"})) {
    scenes.push_back(m);
  }
  for (size_t i = 0; i < scenes.size(); ++i) {
    const std::string id = "scene" + std::to_string(i);
    s.cases.push_back({id + "/tiny", "tiny", *PrepareSquareInput(scenes[i], 416, false)});
    s.cases.push_back({id + "/ssd", "ssd", *PrepareSquareInput(scenes[i], 512, false)});
    s.cases.push_back({id + "/tinyfull", "tiny", *ToRgbFloat(scenes[i]), true});
    s.cases.push_back({id + "/ssdfull", "ssd", *ToRgbFloat(scenes[i]), true});
    // Face crops for the face nets, wherever our detector puts them (inputs only: both sides
    // see the same pixels whatever the crop is).
    auto dets = (*ssd)->DetectBgr(scenes[i]);
    for (size_t d = 0; dets.ok() && d < dets->size() && d < 3; ++d) {
      cv::Rect r = cv::Rect((*dets)[d].box) & cv::Rect(0, 0, scenes[i].cols, scenes[i].rows);
      if (r.width > 8 && r.height > 8)
        AddFaceCases(s, id + "/face" + std::to_string(d), scenes[i](r));
    }
  }
  for (int p = 1; p <= 8; ++p) {
    const fs::path f = shared / "data/faces/orl" / ("s" + std::to_string(p)) / "1.pgm";
    cv::Mat img = cv::imread(f.string(), cv::IMREAD_GRAYSCALE);
    if (!img.empty()) AddFaceCases(s, "orl" + std::to_string(p), img);
  }
  if (s.cases.empty()) {
    s.skip = "no input images: neither " + demo.string() + " (scripts/fetch-face-models.sh) nor " +
             (shared / "data/faces").string() + " exist";
    return s;
  }

  s.node_dir = EnvOr("RUBI_FACEAPI_NODE_DIR", fs::current_path() / "faceapi-node");
  fs::create_directories(s.node_dir);
  // ctest runs each test in its own process, possibly in parallel: the copy + npm ci happen under
  // an flock, and every process uses its own work directory.
  const std::string dir = "'" + s.node_dir.string() + "'";
  const std::string cmd = "cd " + dir + " && flock .install.lock sh -c '" + "cp " +
                          (kRepo / "tests/node").string() + "/package.json " +
                          (kRepo / "tests/node").string() + "/package-lock.json " +
                          (kRepo / "tests/node").string() +
                          "/reference.mjs . && (test -d node_modules/@vladmandic/face-api || " +
                          "npm ci --no-audit --no-fund --loglevel=error > npm-ci.log 2>&1)'";
  if (std::system(cmd.c_str()) != 0) {
    s.skip = "installing the Node reference failed in " + s.node_dir.string() +
             " (see npm-ci.log there; npm ci needs the npm registry or a warm cache once)";
  }
  return s;
}

// Runs the reference on every case of `net` (once per process and net).
absl::Status RunReference(Suite& s, const std::string& net) {
  if (s.ran.count(net)) return absl::OkStatus();
  s.ran.insert(net);
  const fs::path work = s.node_dir / ("work-" + std::to_string(::getpid()) + "-" + net);
  fs::create_directories(work);
  json job = {{"model_dir", s.model_dir.string()}, {"cases", json::array()}};
  for (size_t i = 0; i < s.cases.size(); ++i) {
    const Case& c = s.cases[i];
    if (c.net != net) continue;
    const fs::path raw = work / ("case" + std::to_string(i) + ".f32");
    WriteRaw(c.input, raw);
    json entry = {{"id", c.id},
                  {"net", c.net},
                  {"raw", raw.string()},
                  {"size", c.full ? (c.net == "tiny" ? 416 : 512) : c.input.rows},
                  {"score_threshold", 0.5}};
    if (c.full) {
      entry["height"] = c.input.rows;
      entry["width"] = c.input.cols;
    }
    job["cases"].push_back(entry);
  }
  std::ofstream(work / "job.json") << job.dump();
  const std::string cmd = "node '" + (s.node_dir / "reference.mjs").string() + "' '" +
                          (work / "job.json").string() + "' '" + (work / "out.json").string() +
                          "' > '" + (work / "node.log").string() + "' 2>&1";
  if (std::system(cmd.c_str()) != 0) {
    return absl::InternalError("reference.mjs failed; see " + (work / "node.log").string());
  }
  std::ifstream in(work / "out.json");
  const json out = json::parse(in, nullptr, false);
  if (out.is_discarded()) return absl::InternalError("unparsable " + (work / "out.json").string());
  for (const json& r : out["results"]) s.results[r["id"].get<std::string>()] = r;
  fs::remove_all(work);
  return absl::OkStatus();
}

Suite& GetSuite() {
  static Suite suite = BuildSuite();
  return suite;
}

#define REQUIRE_SUITE()      \
  Suite& suite = GetSuite(); \
  if (!suite.skip.empty()) GTEST_SKIP() << suite.skip

#define REQUIRE_REFERENCE(net)                          \
  do {                                                  \
    absl::Status ref_status = RunReference(suite, net); \
    ASSERT_TRUE(ref_status.ok()) << ref_status;         \
  } while (0)

std::vector<float> Floats(const json& j) { return j.get<std::vector<float>>(); }

double Iou(const cv::Rect2f& a, const cv::Rect2f& b) {
  const double inter = (a & b).area();
  return inter / (a.area() + b.area() - inter);
}

// Every reference detection has exactly one of ours matching it, and the counts agree.
void ExpectSameDetections(const std::string& id, const std::vector<FaceDetection>& ours,
                          const json& theirs, double& max_score_diff) {
  ASSERT_EQ(ours.size(), theirs.size()) << id;
  for (const json& t : theirs) {
    const cv::Rect2f tb(t["x"].get<float>(), t["y"].get<float>(), t["w"].get<float>(),
                        t["h"].get<float>());
    double best = 0.0;
    const FaceDetection* match = nullptr;
    for (const FaceDetection& o : ours) {
      if (Iou(o.box, tb) > best) {
        best = Iou(o.box, tb);
        match = &o;
      }
    }
    ASSERT_NE(match, nullptr) << id;
    EXPECT_GT(best, kMatchIou) << id;
    const double ds = std::abs(match->score - t["score"].get<double>());
    EXPECT_LT(ds, kDetScoreTol) << id;
    max_score_diff = std::max(max_score_diff, ds);
  }
}

template <typename RunFn>
void CompareFlat(const std::string& net, double scale, double tol, RunFn run) {
  REQUIRE_SUITE();
  REQUIRE_REFERENCE(net);
  double max_diff = 0.0;
  int n = 0;
  for (const Case& c : suite.cases) {
    if (c.net != net || c.full) continue;
    std::vector<float> ours = run(c.input);
    const std::vector<float> ref = Floats(suite.results.at(c.id)["output"]);
    ASSERT_EQ(ours.size(), ref.size()) << c.id;
    for (size_t i = 0; i < ref.size(); ++i) {
      max_diff = std::max(max_diff, std::abs(static_cast<double>(ours[i]) - ref[i]) * scale);
    }
    ++n;
  }
  if (n == 0) GTEST_SKIP() << "no " << net << " inputs";
  std::printf("[ agreement ] %s: %d inputs, max abs diff %.3g (tolerance %.3g)\n", net.c_str(), n,
              max_diff, tol);
  EXPECT_LE(max_diff, tol);
}

// Every test runs once per inference library (net_backend.h): both must match the reference.
class FaceApiAgreement : public ::testing::TestWithParam<NetBackend> {};

TEST_P(FaceApiAgreement, ExpressionProbabilities) {
  REQUIRE_SUITE();
  auto net = FaceExpressionNet::Create(suite.model_dir, GetParam());
  ASSERT_TRUE(net.ok()) << net.status();
  int same_top = 0, n = 0;
  CompareFlat("expression", 1.0, kProbabilityTol, [&](const cv::Mat& in) {
    auto p = (*net)->Run(in);
    EXPECT_TRUE(p.ok()) << p.status();
    return std::vector<float>(p->begin(), p->end());
  });
  for (const Case& c : suite.cases) {
    if (c.net != "expression") continue;
    auto p = (*net)->Run(c.input);
    const std::vector<float> ref = Floats(suite.results.at(c.id)["output"]);
    same_top += std::max_element(p->begin(), p->end()) - p->begin() ==
                std::max_element(ref.begin(), ref.end()) - ref.begin();
    ++n;
  }
  EXPECT_EQ(same_top, n);
}

void CompareLandmarks(const std::string& net_name, bool tiny, NetBackend backend) {
  REQUIRE_SUITE();
  auto net = FaceLandmark68Net::Create(suite.model_dir, tiny, backend);
  ASSERT_TRUE(net.ok()) << net.status();
  CompareFlat(net_name, 112.0, kLandmarkTolPx, [&](const cv::Mat& in) {
    auto pts = (*net)->Run(in);
    EXPECT_TRUE(pts.ok()) << pts.status();
    std::vector<float> flat;
    for (const cv::Point2f& p : *pts) {
      flat.push_back(p.x);
      flat.push_back(p.y);
    }
    return flat;
  });
}

TEST_P(FaceApiAgreement, Landmarks68) { CompareLandmarks("landmark68", false, GetParam()); }
TEST_P(FaceApiAgreement, Landmarks68Tiny) { CompareLandmarks("landmark68tiny", true, GetParam()); }

TEST_P(FaceApiAgreement, RecognitionDescriptor) {
  REQUIRE_SUITE();
  auto net = FaceRecognitionNet::Create(suite.model_dir, GetParam());
  ASSERT_TRUE(net.ok()) << net.status();
  CompareFlat("recognition", 1.0, kDescriptorTol, [&](const cv::Mat& in) {
    auto d = (*net)->Run(in);
    EXPECT_TRUE(d.ok()) << d.status();
    return std::vector<float>(d->begin(), d->end());
  });
}

TinyFaceDetector::Options TinyOptions(NetBackend backend) {
  TinyFaceDetector::Options o;
  o.backend = backend;
  return o;
}

SsdMobilenetV1::Options SsdOptions(NetBackend backend) {
  SsdMobilenetV1::Options o;
  o.backend = backend;
  return o;
}

TEST_P(FaceApiAgreement, TinyFaceDetector) {
  REQUIRE_SUITE();
  auto net = TinyFaceDetector::Create(suite.model_dir, TinyOptions(GetParam()));
  ASSERT_TRUE(net.ok()) << net.status();
  // Reference grid is NHWC [1, S, S, 25]; ours NCHW [1, 25, S, S].
  CompareFlat("tiny", 1.0, kGridTol, [&](const cv::Mat& in) {
    auto grid = (*net)->Forward(in);
    EXPECT_TRUE(grid.ok()) << grid.status();
    const int ch = grid->size[1], s = grid->size[2];
    std::vector<float> nhwc(grid->total());
    const float* g = grid->ptr<float>();
    for (int c = 0; c < ch; ++c) {
      for (int i = 0; i < s * s; ++i) nhwc[static_cast<size_t>(i) * ch + c] = g[c * s * s + i];
    }
    return nhwc;
  });
  double max_score_diff = 0.0;
  int faces = 0;
  for (const Case& c : suite.cases) {
    if (c.net != "tiny" || c.full) continue;
    auto dets = (*net)->Detect(c.input);
    ASSERT_TRUE(dets.ok()) << dets.status();
    ExpectSameDetections(c.id, *dets, suite.results.at(c.id)["detections"], max_score_diff);
    faces += static_cast<int>(dets->size());
  }
  std::printf("[ agreement ] tiny detections: %d faces matched, max score diff %.3g\n", faces,
              max_score_diff);
}

TEST_P(FaceApiAgreement, SsdMobilenetV1) {
  REQUIRE_SUITE();
  auto net = SsdMobilenetV1::Create(suite.model_dir, SsdOptions(GetParam()));
  ASSERT_TRUE(net.ok()) << net.status();
  double max_box = 0.0;
  CompareFlat("ssd", 1.0, kSsdScoreTol, [&](const cv::Mat& in) {
    auto raw = (*net)->Forward(in);
    EXPECT_TRUE(raw.ok()) << raw.status();
    return raw->scores;
  });
  double max_score_diff = 0.0;
  int faces = 0;
  for (const Case& c : suite.cases) {
    if (c.net != "ssd" || c.full) continue;
    auto raw = (*net)->Forward(c.input);
    ASSERT_TRUE(raw.ok()) << raw.status();
    const std::vector<float> ref = Floats(suite.results.at(c.id)["boxes"]);
    ASSERT_EQ(ref.size(), raw->boxes.size() * 4);
    for (size_t i = 0; i < raw->boxes.size(); ++i) {
      for (int k = 0; k < 4; ++k) {
        max_box =
            std::max(max_box, std::abs(static_cast<double>(raw->boxes[i][k]) - ref[i * 4 + k]));
      }
    }
    auto dets = (*net)->Detect(c.input);
    ASSERT_TRUE(dets.ok()) << dets.status();
    ExpectSameDetections(c.id, *dets, suite.results.at(c.id)["detections"], max_score_diff);
    faces += static_cast<int>(dets->size());
  }
  std::printf(
      "[ agreement ] ssd boxes max abs diff %.3g (tolerance %.3g); %d faces matched, max "
      "score diff %.3g\n",
      max_box, kSsdBoxTol, faces, max_score_diff);
  EXPECT_LE(max_box, kSsdBoxTol);
}

// Whole images through the BGR conveniences: our padding + tf-style resize + box rescaling
// against the package's own toBatchTensor and result mapping. Boxes compared relative to the
// image, as the package's relativeBox.
TEST_P(FaceApiAgreement, DetectorsOnWholeImages) {
  REQUIRE_SUITE();
  REQUIRE_REFERENCE("tiny");
  REQUIRE_REFERENCE("ssd");
  auto tiny = TinyFaceDetector::Create(suite.model_dir, TinyOptions(GetParam()));
  auto ssd = SsdMobilenetV1::Create(suite.model_dir, SsdOptions(GetParam()));
  ASSERT_TRUE(tiny.ok() && ssd.ok());
  double max_score_diff = 0.0, max_grid = 0.0;
  int faces = 0, images = 0;
  for (const Case& c : suite.cases) {
    if (!c.full) continue;
    cv::Mat bgr8;
    cv::Mat rgb8;
    c.input.convertTo(rgb8, CV_8UC3);
    cv::cvtColor(rgb8, bgr8, cv::COLOR_RGB2BGR);
    auto dets = c.net == "tiny" ? (*tiny)->DetectBgr(bgr8) : (*ssd)->DetectBgr(bgr8);
    ASSERT_TRUE(dets.ok()) << dets.status();
    for (FaceDetection& d : *dets) {
      d.box = cv::Rect2f(d.box.x / c.input.cols, d.box.y / c.input.rows, d.box.width / c.input.cols,
                         d.box.height / c.input.rows);
    }
    ExpectSameDetections(c.id, *dets, suite.results.at(c.id)["detections"], max_score_diff);
    faces += static_cast<int>(dets->size());
    ++images;
    if (c.net == "tiny") {  // the raw grid checks the resize itself
      auto grid = (*tiny)->Forward(*PrepareSquareInput(bgr8, 416, false));
      ASSERT_TRUE(grid.ok());
      const std::vector<float> ref = Floats(suite.results.at(c.id)["output"]);
      const int s = grid->size[2];
      for (int ch = 0; ch < 25; ++ch) {
        for (int i = 0; i < s * s; ++i) {
          max_grid =
              std::max(max_grid, std::abs(static_cast<double>(grid->ptr<float>()[ch * s * s + i]) -
                                          ref[static_cast<size_t>(i) * 25 + ch]));
        }
      }
    }
  }
  if (images == 0) GTEST_SKIP() << "no whole-image inputs";
  std::printf(
      "[ agreement ] whole images: %d images, %d faces matched, max score diff %.3g, "
      "tiny grid max abs diff %.3g\n",
      images, faces, max_score_diff, max_grid);
  EXPECT_LE(max_grid, kGridTol);
}

INSTANTIATE_TEST_SUITE_P(Backends, FaceApiAgreement,
                         ::testing::Values(NetBackend::kXnnpack, NetBackend::kOpenCv),
                         [](const ::testing::TestParamInfo<NetBackend>& info) {
                           return std::string(NetBackendName(info.param));
                         });

}  // namespace
}  // namespace rubi::faces
