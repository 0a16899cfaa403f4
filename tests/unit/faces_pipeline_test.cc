// FacePipeline end to end on real faces (models/faces/pipeline.h), plus the detector factory and
// expression mapping. Needs the face-api weights (scripts/fetch-face-models.sh; directory from
// $RUBI_FACEAPI_DIR, else $RUBI_MODELS/face-api, else <repo>/var/models/face-api) and the ORL /
// Yale images under RUBI_SHARED_DIR/data/faces; each test that needs them skips and says so.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "models/faces/pipeline.h"

namespace rubi::faces {
namespace {

namespace fs = std::filesystem;

const fs::path kRepo = fs::path(__FILE__).parent_path().parent_path().parent_path();
const fs::path kFaces = fs::path(RUBI_SHARED_DIR) / "data" / "faces";

fs::path FaceApiDir() {
  if (const char* v = std::getenv("RUBI_FACEAPI_DIR"); v && *v) return v;
  if (const char* v = std::getenv("RUBI_MODELS"); v && *v) return fs::path(v) / "face-api";
  return kRepo / "var" / "models" / "face-api";
}

bool HaveWeights() {
  return fs::exists(FaceApiDir() / "face_recognition_model-weights_manifest.json");
}

#define REQUIRE_WEIGHTS()                                    \
  if (!HaveWeights())                                        \
  GTEST_SKIP() << "face-api weights not in " << FaceApiDir() \
               << " (run scripts/fetch-face-models.sh or set RUBI_FACEAPI_DIR)"
#define REQUIRE_DATA(sub)        \
  if (!fs::exists(kFaces / sub)) \
  GTEST_SKIP() << (kFaces / sub) << " absent (shared test data; see ../shared/data/README.md)"

cv::Mat Yale(const std::string& name) {
  return cv::imread((kFaces / "yale" / "png" / (name + ".png")).string(), cv::IMREAD_GRAYSCALE);
}

PipelineConfig Config(IdentityPipeline id) {
  PipelineConfig c;
  c.detector.faceapi_dir = FaceApiDir();
  c.detector.kind = DetectorKind::kTinyFaceDetector;
  c.identity = id;
  c.workers = 1;
  return c;
}

TEST(Expressions, MapsFaceApiOrderToChannels) {
  // neutral, happy, sad, angry, fearful, disgusted, surprised
  const Expressions e = ExpressionsFromFaceApi({0.01f, 0.5f, 0.02f, 0.03f, 0.04f, 0.1f, 0.3f});
  EXPECT_FLOAT_EQ(e.neutral, 0.01f);
  EXPECT_FLOAT_EQ(e.joy, 0.5f);
  EXPECT_FLOAT_EQ(e.sadness, 0.02f);
  EXPECT_FLOAT_EQ(e.anger, 0.03f);
  EXPECT_FLOAT_EQ(e.fear, 0.04f);
  EXPECT_FLOAT_EQ(e.disgust, 0.1f);
  EXPECT_FLOAT_EQ(e.surprise, 0.3f);
}

TEST(DetectorFactory, NamesAndErrors) {
  EXPECT_STREQ(DetectorName(DetectorKind::kSsdMobilenetV1), "ssd");
  EXPECT_EQ(*ParseDetectorName("yunet"), DetectorKind::kYuNet);
  EXPECT_EQ(ParseDetectorName("dlib").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(*ParseIdentityPipeline("classic"), IdentityPipeline::kClassic);
  EXPECT_EQ(ParseIdentityPipeline("lbp").status().code(), absl::StatusCode::kInvalidArgument);

  DetectorConfig c;
  c.kind = DetectorKind::kYuNet;
  auto yunet = MakeFaceDetector(c);
  EXPECT_EQ(yunet.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(yunet.status().message().find("none is configured"), std::string::npos);
  c.yunet_model = "/nonexistent/yunet.onnx";
  EXPECT_EQ(MakeFaceDetector(c).status().code(), absl::StatusCode::kNotFound);
  c.kind = DetectorKind::kHaar;
  c.haar_cascade = "/nonexistent/cascade.xml";
  auto haar = MakeFaceDetector(c);
  EXPECT_EQ(haar.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(haar.status().message().find("/nonexistent/cascade.xml"), std::string::npos);
  c.kind = DetectorKind::kTinyFaceDetector;
  auto tiny = MakeFaceDetector(c);  // no weights directory
  EXPECT_EQ(tiny.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(tiny.status().message().find("fetch-face-models.sh"), std::string::npos);
  c.faceapi_dir = "/nonexistent/face-api";
  EXPECT_EQ(MakeFaceDetector(c).status().code(), absl::StatusCode::kNotFound);
  c.tiny_input_size = 300;  // not a multiple of 32
  EXPECT_EQ(MakeFaceDetector(c).status().code(), absl::StatusCode::kInvalidArgument);
  c.tiny_input_size = 320;
  c.min_face_pixels = 0;
  EXPECT_EQ(MakeFaceDetector(c).status().code(), absl::StatusCode::kInvalidArgument);
  // Without face-api weights or YuNet the best this machine has is Haar.
  EXPECT_EQ(BestAvailableDetector(DetectorConfig{}), DetectorKind::kHaar);
}

TEST(Detectors, HaarFindsTheYaleFace) {
  REQUIRE_DATA("yale");
  DetectorConfig c;
  c.kind = DetectorKind::kHaar;
  auto det = MakeFaceDetector(c);
  ASSERT_TRUE(det.ok()) << det.status();
  auto faces = (*det)->Detect(Yale("subject02.normal"));
  ASSERT_TRUE(faces.ok());
  ASSERT_EQ(faces->size(), 1u);
  EXPECT_GT((*faces)[0].box.width, 60);
  EXPECT_FLOAT_EQ((*faces)[0].score, 1.0f);
  EXPECT_EQ((*det)->Detect(cv::Mat()).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Pipeline, AnalyzeOneFace) {
  REQUIRE_WEIGHTS();
  REQUIRE_DATA("yale");
  auto p = FacePipeline::Create(Config(IdentityPipeline::kDeep));
  ASSERT_TRUE(p.ok()) << p.status();
  const cv::Mat happy = Yale("subject03.happy");
  auto r = (*p)->Analyze(happy, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->faces.size(), 1u);
  const AnalyzedFace& f = r->faces[0];
  ASSERT_EQ(f.landmarks.size(), 68u);
  const cv::Rect2f grown(f.detection.box.x - 20, f.detection.box.y - 20, f.detection.box.width + 40,
                         f.detection.box.height + 40);
  for (const cv::Point2f& q : f.landmarks) EXPECT_TRUE(grown.contains(q)) << q;
  // Eyes above the mouth, left eye left of the right eye.
  EXPECT_LT(f.landmarks[36].x, f.landmarks[45].x);
  EXPECT_LT(f.landmarks[36].y, f.landmarks[57].y);
  EXPECT_EQ(f.feature.size(), 128u);
  EXPECT_FALSE(f.identity.has_value());
  const Expressions& e = f.expressions;
  EXPECT_NEAR(e.anger + e.disgust + e.fear + e.joy + e.sadness + e.surprise + e.neutral, 1.0, 1e-4);
  EXPECT_GT(e.joy, 0.9f);  // a broad smile
  EXPECT_GT(r->times.detect_ms, 0);
  EXPECT_GT(r->times.identity_ms, 0);

  // Identity: enrolled with this person's normal image and another person's.
  std::vector<LabelledFeature> enrolled;
  for (const char* who : {"subject03", "subject07"}) {
    auto feat = (*p)->EnrollmentFeature(Yale(std::string(who) + ".normal"), false);
    ASSERT_TRUE(feat.ok()) << feat.status();
    enrolled.push_back({who, *feat});
  }
  auto clf = TrainIdentityClassifier(IdentityPipeline::kDeep, enrolled);
  ASSERT_TRUE(clf.ok());
  r = (*p)->Analyze(happy, clf->get());
  ASSERT_TRUE(r.ok());
  ASSERT_TRUE(r->faces[0].identity.has_value());
  EXPECT_TRUE(r->faces[0].identity->known);
  EXPECT_EQ(r->faces[0].identity->person_id, "subject03");

  auto classic =
      TrainIdentityClassifier(IdentityPipeline::kClassic, {{"x", std::vector<float>(10, 0.0f)}});
  ASSERT_TRUE(classic.ok());
  EXPECT_EQ((*p)->Analyze(happy, classic->get()).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*p)->Analyze(cv::Mat(), nullptr).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*p)->Analyze(cv::Mat(10, 10, CV_16UC1), nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(Pipeline, EnrolmentRefusesNoFaceAndTwoFaces) {
  REQUIRE_WEIGHTS();
  REQUIRE_DATA("yale");
  auto p = FacePipeline::Create(Config(IdentityPipeline::kDeep));
  ASSERT_TRUE(p.ok()) << p.status();
  const cv::Mat blank(240, 320, CV_8UC3, cv::Scalar(128, 128, 128));
  auto none = (*p)->EnrollmentFeature(blank, false);
  EXPECT_EQ(none.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(none.status().message().find("no face found in the image"), std::string::npos);
  // Two Yale scenes side by side: two faces.
  cv::Mat two;
  cv::hconcat(Yale("subject01.normal"), Yale("subject05.normal"), two);
  auto both = (*p)->EnrollmentFeature(two, false);
  EXPECT_EQ(both.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(
      both.status().message().find("2 faces found; an enrolment image must show exactly one face"),
      std::string::npos)
      << both.status();
  // Analyze sees both, largest first; max_faces caps.
  auto r = (*p)->Analyze(two, nullptr);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->faces.size(), 2u);
  EXPECT_GE(r->faces[0].detection.box.area(), r->faces[1].detection.box.area());
  PipelineConfig one = Config(IdentityPipeline::kDeep);
  one.max_faces = 1;
  auto p1 = FacePipeline::Create(one);
  ASSERT_TRUE(p1.ok());
  auto r1 = (*p1)->Analyze(two, nullptr);
  ASSERT_TRUE(r1.ok());
  ASSERT_EQ(r1->faces.size(), 1u);
  EXPECT_FLOAT_EQ(r1->faces[0].detection.box.area(), r->faces[0].detection.box.area());
  // A face crop needs no detection.
  auto crop = (*p)->EnrollmentFeature(blank, true);
  EXPECT_TRUE(crop.ok()) << crop.status();
}

// ORL, 10 people, images 1-5 enrol, 6-10 test (50 tests) through EnrollmentFeature crops.
double OrlAccuracy(IdentityPipeline id) {
  auto p = FacePipeline::Create([&] {
    PipelineConfig c = Config(id);
    c.expressions = false;
    return c;
  }());
  if (!p.ok()) return -1;
  std::vector<LabelledFeature> train, test;
  for (int s = 1; s <= 10; ++s) {
    for (int i = 1; i <= 10; ++i) {
      const cv::Mat m = cv::imread(
          (kFaces / "orl" / ("s" + std::to_string(s)) / (std::to_string(i) + ".pgm")).string(),
          cv::IMREAD_GRAYSCALE);
      auto f = (*p)->EnrollmentFeature(m, true);
      if (!f.ok()) return -1;
      (i <= 5 ? train : test).push_back({"s" + std::to_string(s), *f});
    }
  }
  IdentityTrainOptions o;
  o.threshold_override = std::numeric_limits<float>::infinity();
  auto clf = TrainIdentityClassifier(id, train, o);
  if (!clf.ok()) return -1;
  int right = 0;
  for (const auto& t : test) right += (*clf)->Classify(t.feature).person_id == t.person_id;
  return static_cast<double>(right) / test.size();
}

TEST(Pipeline, OrlSubsetIdentity) {
  REQUIRE_WEIGHTS();
  REQUIRE_DATA("orl");
  // Full-ORL figures are 100% classic / 98.5% deep (docs/faces-results.md); 10 people leave
  // room for one or two errors of 50.
  EXPECT_GE(OrlAccuracy(IdentityPipeline::kDeep), 0.94);
  EXPECT_GE(OrlAccuracy(IdentityPipeline::kClassic), 0.94);
}

}  // namespace
}  // namespace rubi::faces
