// Agreement of rubi's native AgeGenderNet (models/faces/age_gender_net.h) with the JS library:
// @vladmandic/face-api 1.7.15 on @tensorflow/tfjs-backend-wasm in Node, run by
// tests/node/age_gender_reference.mjs on the *same preprocessed 112x112 input floats*, on both
// backends (XNNPACK and OpenCV dnn).
//
// Inputs: faces of the package's demo photos (located by our SSD detector; the crop is only an
// input, both sides see the same pixels), ORL images (pre-cropped faces) and Yale scenes' faces.
// Needs (each missing piece skips with a message): the weights (scripts/fetch-face-models.sh or
// RUBI_MODELS), node on PATH and the npm packages of tests/node (copied into <cwd>/faceapi-node
// and `npm ci`-ed there when absent, exactly as faceapi_agreement_test does; RUBI_FACEAPI_NODE_DIR
// may point at a ready copy), and images (demo photos and/or ${RUBI_SHARED_DIR}/data/faces).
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
#include <string>
#include <vector>

#include "models/faces/age_gender_net.h"
#include "models/faces/faceapi_nets.h"
#include "models/faces/preprocess.h"
#include "nlohmann/json.hpp"

namespace rubi::faces {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

// The same float32 maths in another order (as for the other nets, whose measured differences are
// rounding-level): a year of age would be an architecture error many orders above these.
// Measured (22 faces): age 1.1e-5 / 1.5e-5 years, male probability 3.7e-7 / 3.0e-7 (xnnpack /
// opencv).
constexpr double kAgeTolYears = 1e-3;
constexpr double kProbabilityTol = 1e-5;

const fs::path kRepo = fs::path(__FILE__).parent_path().parent_path().parent_path();

fs::path EnvOr(const char* name, const fs::path& fallback) {
  const char* v = std::getenv(name);
  return v && *v ? fs::path(v) : fallback;
}

struct Case {
  std::string id;
  cv::Mat input;  // CV_32FC3 RGB [0, 255], 112x112
};

struct Suite {
  std::string skip;   // non-empty: every test skips, saying why
  std::string error;  // non-empty: the reference ran and failed (a test failure)
  fs::path model_dir;
  std::vector<Case> cases;
  std::map<std::string, json> results;  // by case id
};

void WriteRaw(const cv::Mat& m, const fs::path& path) {
  std::ofstream out(path, std::ios::binary);
  const cv::Mat dense = m.isContinuous() ? m : m.clone();
  out.write(reinterpret_cast<const char*>(dense.ptr<float>()),
            static_cast<std::streamsize>(dense.total() * dense.elemSize()));
}

void AddCrop(Suite& s, const std::string& id, const cv::Mat& crop) {
  auto in = PrepareSquareInput(crop, AgeGenderNet::kInputSize, true);
  if (in.ok()) s.cases.push_back({id, *in});
}

Suite BuildSuite() {
  Suite s;
  s.model_dir = EnvOr("RUBI_MODELS", kRepo / "var" / "models") / "face-api";
  if (!fs::exists(s.model_dir / "age_gender_model-weights_manifest.json")) {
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
  std::vector<std::pair<std::string, cv::Mat>> scenes;
  for (const char* n : {"sample1.jpg", "sample2.jpg", "sample3.jpg", "sample4.jpg"}) {
    cv::Mat m = cv::imread((demo / n).string(), cv::IMREAD_COLOR);
    if (!m.empty()) scenes.emplace_back(n, m);
  }
  for (const char* n : {"subject02.happy.png", "subject07.leftlight.png"}) {
    cv::Mat m = cv::imread((shared / "data/faces/yale/png" / n).string(), cv::IMREAD_COLOR);
    if (!m.empty()) scenes.emplace_back(n, m);
  }
  for (const auto& [name, img] : scenes) {
    auto dets = (*ssd)->DetectBgr(img);
    for (size_t d = 0; dets.ok() && d < dets->size() && d < 3; ++d) {
      const cv::Rect r = cv::Rect((*dets)[d].box) & cv::Rect(0, 0, img.cols, img.rows);
      if (r.width > 8 && r.height > 8) AddCrop(s, name + "/face" + std::to_string(d), img(r));
    }
  }
  for (int p = 1; p <= 8; ++p) {
    const fs::path f = shared / "data/faces/orl" / ("s" + std::to_string(p)) / "1.pgm";
    cv::Mat img = cv::imread(f.string(), cv::IMREAD_GRAYSCALE);
    if (!img.empty()) AddCrop(s, "orl/s" + std::to_string(p), img);
  }
  if (s.cases.empty()) {
    s.skip = "no input images: neither " + demo.string() + " (scripts/fetch-face-models.sh) nor " +
             (shared / "data/faces").string() + " exist";
    return s;
  }
  const fs::path node_dir = EnvOr("RUBI_FACEAPI_NODE_DIR", fs::current_path() / "faceapi-node");
  fs::create_directories(node_dir);
  const std::string src = (kRepo / "tests/node").string();
  const std::string install = "cd '" + node_dir.string() + "' && flock .install.lock sh -c 'cp " +
                              src + "/package.json " + src + "/package-lock.json " + src +
                              "/age_gender_reference.mjs . && (test -d node_modules/@vladmandic/" +
                              "face-api || npm ci --no-audit --no-fund --loglevel=error > " +
                              "npm-ci.log 2>&1)'";
  if (std::system(install.c_str()) != 0) {
    s.skip = "installing the Node reference failed in " + node_dir.string() +
             " (see npm-ci.log there; npm ci needs the npm registry or a warm cache once)";
    return s;
  }
  const fs::path work = node_dir / ("work-" + std::to_string(::getpid()) + "-agegender");
  fs::create_directories(work);
  json job = {{"model_dir", s.model_dir.string()}, {"cases", json::array()}};
  for (size_t i = 0; i < s.cases.size(); ++i) {
    const fs::path raw = work / ("case" + std::to_string(i) + ".f32");
    WriteRaw(s.cases[i].input, raw);
    job["cases"].push_back({{"id", s.cases[i].id}, {"raw", raw.string()}});
  }
  std::ofstream(work / "job.json") << job.dump();
  const std::string run = "node '" + (node_dir / "age_gender_reference.mjs").string() + "' '" +
                          (work / "job.json").string() + "' '" + (work / "out.json").string() +
                          "' > '" + (work / "node.log").string() + "' 2>&1";
  if (std::system(run.c_str()) != 0) {
    s.error = "age_gender_reference.mjs failed; see " + (work / "node.log").string();
    return s;
  }
  std::ifstream in(work / "out.json");
  const json out = json::parse(in, nullptr, false);
  if (!out.is_discarded()) {
    for (const json& r : out["results"]) s.results[r["id"].get<std::string>()] = r;
  }
  fs::remove_all(work);
  return s;
}

Suite& GetSuite() {
  static Suite suite = BuildSuite();
  return suite;
}

class FaceApiAgeAgreement : public ::testing::TestWithParam<NetBackend> {};

TEST_P(FaceApiAgeAgreement, AgeAndGenderMatchTheJsLibrary) {
  Suite& suite = GetSuite();
  if (!suite.skip.empty()) GTEST_SKIP() << suite.skip;
  ASSERT_TRUE(suite.error.empty()) << suite.error;
  auto net = AgeGenderNet::Create(suite.model_dir, GetParam());
  ASSERT_TRUE(net.ok()) << net.status();
  double max_age = 0.0, max_p = 0.0;
  int same_gender = 0;
  for (const Case& c : suite.cases) {
    ASSERT_TRUE(suite.results.count(c.id)) << "no reference result for " << c.id;
    const json& ref = suite.results.at(c.id);
    auto r = (*net)->Run(c.input);
    ASSERT_TRUE(r.ok()) << r.status();
    const double da = std::abs(r->age_years - ref["age"].get<double>());
    const double dp = std::abs(r->male_probability - ref["male_probability"].get<double>());
    EXPECT_LE(da, kAgeTolYears) << c.id << ": ours " << r->age_years << ", face-api " << ref["age"];
    EXPECT_LE(dp, kProbabilityTol) << c.id;
    // predictAgeAndGender's summary, as AgeGender reports it.
    same_gender += (r->male() ? "male" : "female") == ref["gender"].get<std::string>();
    EXPECT_NEAR(r->gender_probability(), ref["gender_probability"].get<double>(), kProbabilityTol)
        << c.id;
    max_age = std::max(max_age, da);
    max_p = std::max(max_p, dp);
  }
  EXPECT_EQ(same_gender, static_cast<int>(suite.cases.size()));
  std::printf(
      "[ agreement ] age/gender (%s): %zu faces, max age diff %.3g years (tolerance %.3g), max "
      "male-probability diff %.3g (tolerance %.3g)\n",
      std::string(NetBackendName(GetParam())).c_str(), suite.cases.size(), max_age, kAgeTolYears,
      max_p, kProbabilityTol);
}

// The BGR convenience is the package's preprocessing of a crop: same result as preparing it here.
TEST_P(FaceApiAgeAgreement, RunBgrPadsAndResizesLikeThePackage) {
  Suite& suite = GetSuite();
  if (!suite.skip.empty()) GTEST_SKIP() << suite.skip;
  auto net = AgeGenderNet::Create(suite.model_dir, GetParam());
  ASSERT_TRUE(net.ok()) << net.status();
  cv::Mat crop(90, 70, CV_8UC3);
  cv::randu(crop, 0, 255);
  auto a = (*net)->RunBgr(crop);
  auto b = (*net)->Run(*PrepareSquareInput(crop, AgeGenderNet::kInputSize, true));
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->age_years, b->age_years);
  EXPECT_EQ(a->male_probability, b->male_probability);
  EXPECT_FALSE((*net)->Run(cv::Mat(64, 64, CV_32FC3, cv::Scalar::all(0))).ok());
}

INSTANTIATE_TEST_SUITE_P(Backends, FaceApiAgeAgreement,
                         ::testing::Values(NetBackend::kXnnpack, NetBackend::kOpenCv),
                         [](const ::testing::TestParamInfo<NetBackend>& info) {
                           return std::string(NetBackendName(info.param));
                         });

}  // namespace
}  // namespace rubi::faces
