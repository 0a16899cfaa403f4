// ClusterUnknownFaces (models/faces/unknown_clusters.h): exact partitions of
// hand-made descriptors (average linkage, cannot-link, the threshold edge,
// input validation) and purity/completeness on real ORL faces.
//
// The ORL figures in docs/faces.md come from:
//   build/tests/faces_unknown_clusters_test --gtest_filter='*Orl*'
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "models/faces/pipeline.h"
#include "models/faces/unknown_clusters.h"

namespace rubi::faces {
namespace {

namespace fs = std::filesystem;
using Partition = std::vector<std::vector<int>>;

std::vector<std::vector<float>> Points(std::initializer_list<float> xs) {
  std::vector<std::vector<float>> out;
  for (float x : xs) out.push_back({x});
  return out;
}

Partition Cluster(const std::vector<std::vector<float>>& d, const std::vector<int64_t>& groups,
                  float threshold) {
  UnknownClusterOptions o;
  o.threshold = threshold;
  auto c = ClusterUnknownFaces(d, groups, o);
  EXPECT_TRUE(c.ok()) << c.status();
  return c.ok() ? *c : Partition{};
}

TEST(ClusterUnknownFaces, SeparatesWellApartGroups) {
  // Input order interleaved: the output is ordered by each cluster's lowest index.
  EXPECT_EQ(Cluster(Points({0, 5, 0.1f, 10, 5.1f, 0.2f}), {}, 1.0f),
            (Partition{{0, 2, 5}, {1, 4}, {3}}));
}

TEST(ClusterUnknownFaces, UsesAverageNotSingleLinkage) {
  // 0 and 1 merge at distance 1; then {0, 1} to 2.2 is (2.2 + 1.2) / 2 = 1.7 > 1.5, so 2.2 stays
  // alone although its nearest member is only 1.2 away (single linkage would merge it).
  EXPECT_EQ(Cluster(Points({0, 1, 2.2f}), {}, 1.5f), (Partition{{0, 1}, {2}}));
  EXPECT_EQ(Cluster(Points({0, 1, 2.2f}), {}, 1.75f), (Partition{{0, 1, 2}}));
}

TEST(ClusterUnknownFaces, EuclideanDistanceInSeveralDimensions) {
  // (0,0)-(3,4) is 5 apart, (0,0)-(0,4.5) is 4.5 and (3,4)-(0,4.5) is ~3.04: with threshold
  // 3.1 only the last pair merges, then {1,2} to 0 averages (5 + 4.5) / 2 = 4.75.
  const std::vector<std::vector<float>> d = {{0, 0}, {3, 4}, {0, 4.5f}};
  EXPECT_EQ(Cluster(d, {}, 3.1f), (Partition{{0}, {1, 2}}));
  EXPECT_EQ(Cluster(d, {}, 4.75f), (Partition{{0, 1, 2}}));
}

TEST(ClusterUnknownFaces, CannotLinkKeepsFacesOfOneFrameApart) {
  // Without constraints the three points are one cluster.
  EXPECT_EQ(Cluster(Points({0, 0.1f, 0.2f}), {}, 1.0f), (Partition{{0, 1, 2}}));
  // Faces 0 and 1 are in one frame: 1 and 2 merge (0.1), and {1, 2} can never take 0.
  EXPECT_EQ(Cluster(Points({0, 0.1f, 0.2f}), {7, 7, 8}, 1.0f), (Partition{{0}, {1, 2}}));
  // Identical descriptors in one frame still stay two people.
  EXPECT_EQ(Cluster(Points({3, 3}), {1, 1}, 1.0f), (Partition{{0}, {1}}));
  // The constraint survives merges: 0 and 3 share a frame; {0, 1} and {2, 3} form, and although
  // they are 0.4 apart on average they are not merged.
  EXPECT_EQ(Cluster(Points({0, 0.1f, 0.4f, 0.5f}), {1, 2, 3, 1}, 1.0f),
            (Partition{{0, 1}, {2, 3}}));
  // Distinct groups everywhere are no constraint at all.
  EXPECT_EQ(Cluster(Points({0, 0.1f, 0.4f, 0.5f}), {1, 2, 3, 4}, 1.0f), (Partition{{0, 1, 2, 3}}));
}

TEST(ClusterUnknownFaces, ThresholdIsInclusive) {
  // 0 and 0.5 are exactly 0.5 apart (exact in binary floating point).
  EXPECT_EQ(Cluster(Points({0, 0.5f}), {}, 0.5f), (Partition{{0, 1}}));
  EXPECT_EQ(Cluster(Points({0, 0.5f}), {}, std::nextafter(0.5f, 0.0f)), (Partition{{0}, {1}}));
  EXPECT_EQ(Cluster(Points({2, 2}), {}, 0.0f), (Partition{{0, 1}}));
}

TEST(ClusterUnknownFaces, EmptyAndSingleInput) {
  EXPECT_EQ(Cluster({}, {}, 0.6f), Partition{});
  EXPECT_EQ(Cluster(Points({1}), {5}, 0.6f), (Partition{{0}}));
}

TEST(ClusterUnknownFaces, RejectsBadInput) {
  std::vector<std::vector<float>> too_many(kMaxUnknownClusterFaces + 1, std::vector<float>{0});
  auto s = ClusterUnknownFaces(too_many, {});
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("the limit is 5000"), std::string::npos) << s.status();

  const std::vector<std::vector<float>> ragged = {{0, 1}, {0}};
  s = ClusterUnknownFaces(ragged, {});
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("descriptor 1 has 1 values"), std::string::npos);

  const std::vector<int64_t> one_group = {1};
  s = ClusterUnknownFaces(Points({0, 1}), one_group);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);

  UnknownClusterOptions nan;
  nan.threshold = std::numeric_limits<float>::quiet_NaN();
  s = ClusterUnknownFaces(Points({0, 1}), {}, nan);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(MeasureClusters, HandComputed) {
  // Labels a a a b b c; clusters {0,1,3} {2} {4,5}: majorities 2 + 1 + 1 = 4 of 6 pure;
  // largest parts a:2, b:1, c:1 -> 4 of 6 complete.
  const ClusterQuality q = MeasureClusters({{0, 1, 3}, {2}, {4, 5}}, {0, 0, 0, 1, 1, 2});
  EXPECT_DOUBLE_EQ(q.purity, 4.0 / 6);
  EXPECT_DOUBLE_EQ(q.completeness, 4.0 / 6);
  const ClusterQuality perfect = MeasureClusters({{0, 1}, {2}}, {3, 3, 4});
  EXPECT_DOUBLE_EQ(perfect.purity, 1.0);
  EXPECT_DOUBLE_EQ(perfect.completeness, 1.0);
}

// ---- real faces ----------------------------------------------------------------

const fs::path kRepo = fs::path(__FILE__).parent_path().parent_path().parent_path();
// Measured at the default threshold: purity 1.000, completeness 0.973.
constexpr double kPurityFloor = 0.97;
constexpr double kCompletenessFloor = 0.93;
const fs::path kOrl = fs::path(RUBI_SHARED_DIR) / "data" / "faces" / "orl";

fs::path FaceApiDir() {
  if (const char* v = std::getenv("RUBI_FACEAPI_DIR"); v && *v) return v;
  if (const char* v = std::getenv("RUBI_MODELS"); v && *v) return fs::path(v) / "face-api";
  return kRepo / "var" / "models" / "face-api";
}

TEST(ClusterUnknownFaces, OrlUnenrolledSubjects) {
  if (!fs::exists(FaceApiDir() / "face_recognition_model-weights_manifest.json")) {
    GTEST_SKIP() << "face-api weights not in " << FaceApiDir()
                 << " (run scripts/fetch-face-models.sh or set RUBI_FACEAPI_DIR)";
  }
  if (!fs::exists(kOrl / "s40" / "10.pgm")) {
    GTEST_SKIP() << kOrl << " absent (shared test data; see ../shared/data/README.md)";
  }
  PipelineConfig c;
  c.detector.faceapi_dir = FaceApiDir();
  c.identity = IdentityPipeline::kDeep;
  c.expressions = false;
  c.workers = 1;
  auto p = FacePipeline::Create(c);
  ASSERT_TRUE(p.ok()) << p.status();
  // ORL s11-s40 (30 people nobody enrolled; s1-s10 are the enrolment tests' people), 10 crops each.
  std::vector<std::vector<float>> descriptors;
  std::vector<int> labels;
  std::vector<int64_t> frames;  // image k of subjects 2m and 2m+1 "share a frame"
  for (int s = 11; s <= 40; ++s) {
    for (int i = 1; i <= 10; ++i) {
      const cv::Mat m =
          cv::imread((kOrl / ("s" + std::to_string(s)) / (std::to_string(i) + ".pgm")).string(),
                     cv::IMREAD_GRAYSCALE);
      ASSERT_FALSE(m.empty());
      auto f = (*p)->EnrollmentFeature(m, true);
      ASSERT_TRUE(f.ok()) << f.status();
      descriptors.push_back(*std::move(f));
      labels.push_back(s);
      frames.push_back((s / 2) * 100 + i);
    }
  }
  std::printf("ORL s11-s40, %zu faces (30 people x 10):\n", descriptors.size());
  std::printf("  threshold  constraints  clusters  purity  completeness\n");
  ClusterQuality at_default, constrained;
  for (float t : {0.4f, kDefaultUnknownClusterThreshold, 0.6f, 0.7f}) {
    for (bool with_frames : {false, true}) {
      UnknownClusterOptions o;
      o.threshold = t;
      auto clusters =
          ClusterUnknownFaces(descriptors, with_frames ? frames : std::vector<int64_t>{}, o);
      ASSERT_TRUE(clusters.ok()) << clusters.status();
      const ClusterQuality q = MeasureClusters(*clusters, labels);
      std::printf("  %9.2f  %11s  %8zu  %6.3f  %12.3f\n", t, with_frames ? "pairs" : "none",
                  clusters->size(), q.purity, q.completeness);
      if (t == kDefaultUnknownClusterThreshold) (with_frames ? constrained : at_default) = q;
      if (with_frames) {
        for (const auto& cl : *clusters) {
          for (size_t x = 0; x < cl.size(); ++x) {
            for (size_t y = x + 1; y < cl.size(); ++y) {
              ASSERT_NE(frames[cl[x]], frames[cl[y]]) << "two faces of one frame in one cluster";
            }
          }
        }
      }
    }
  }
  // Floors a little under the measured figures (docs/faces.md, "Naming unknown faces").
  EXPECT_GE(at_default.purity, kPurityFloor);
  EXPECT_GE(at_default.completeness, kCompletenessFloor);
  EXPECT_GE(constrained.purity, kPurityFloor);
  EXPECT_GE(constrained.completeness, kCompletenessFloor);
}

}  // namespace
}  // namespace rubi::faces
