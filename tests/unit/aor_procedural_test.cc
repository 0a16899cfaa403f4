// Procedural toy objects (models/aor_learn/procedural.h): determinism under
// the seed, a valid track dataset, monotone angles, views that change with the
// wrist angle, and family members that look alike from behind only.
#include <filesystem>
#include <fstream>
#include <iterator>
#include <numbers>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/aor_learn/dataset.h"
#include "models/aor_learn/procedural.h"
#include "opencv2/imgproc.hpp"

namespace rubi::aor::learn {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::string Bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class ProceduralTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("rubi_aor_proc_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
             "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
  }
  void TearDown() override { fs::remove_all(root_); }
  ProceduralOptions Small(const std::string& sub, uint64_t seed) const {
    ProceduralOptions o;
    o.out_dir = root_ / sub;
    o.seed = seed;
    o.num_objects = 3;
    o.train_grasps = 2;
    o.test_grasps = 1;
    o.frames = 5;
    o.image_size = 48;
    o.photo_dir = root_ / "no-photos";  // procedural clutter: no dependency on opencv-doc
    return o;
  }
  fs::path root_;
};

TEST_F(ProceduralTest, SameSeedGivesByteIdenticalDatasetOtherSeedDoesNot) {
  ASSERT_TRUE(ProceduralPhotos(Small("a", 1)).empty());
  auto a = BuildProceduralDataset(Small("a", 1));
  auto b = BuildProceduralDataset(Small("b", 1));
  auto c = BuildProceduralDataset(Small("c", 2));
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(Bytes(root_ / "a" / "tracks.json"), Bytes(root_ / "b" / "tracks.json"));
  int differ_c = 0, frames = 0;
  for (const auto& t : a->tracks) {
    for (const auto& f : t.frames) {
      const std::string pa = Bytes(a->ImagePath(f));
      ASSERT_FALSE(pa.empty()) << f.image;
      EXPECT_EQ(pa, Bytes(root_ / "b" / f.image)) << f.image;
      differ_c += pa != Bytes(root_ / "c" / f.image);
      ++frames;
    }
  }
  EXPECT_EQ(frames, 3 * 2 * 3 * 5);
  EXPECT_EQ(differ_c, frames);  // another seed: other objects and nuisances everywhere
}

TEST_F(ProceduralTest, WritesAValidTrackDatasetWithMonotoneAnglesAndBoxes) {
  ASSERT_TRUE(BuildProceduralDataset(Small("a", 7)).ok());
  auto ds = ReadTrackDataset(root_ / "a");  // the reader's checks, images included
  ASSERT_TRUE(ds.ok()) << ds.status();
  EXPECT_EQ(ds->labels, (std::vector<std::string>{"toy01", "toy02", "toy03"}));
  ASSERT_EQ(ds->tracks.size(), 3u * 2 * 3);  // objects x arms x (2 train + 1 test)
  int train[3][2] = {}, test[3][2] = {};
  for (const auto& t : ds->tracks) {
    (t.split == Split::kTrain ? train : test)[t.label][static_cast<int>(t.arm)]++;
    ASSERT_EQ(t.frames.size(), 5u) << t.id;
    EXPECT_EQ(t.frames.front().angle, 0.0);
    EXPECT_DOUBLE_EQ(t.frames.back().angle, std::numbers::pi);
    for (size_t k = 0; k < t.frames.size(); ++k) {
      EXPECT_NEAR(t.frames[k].angle, k * std::numbers::pi / 4, 1e-12) << t.id;
      if (k > 0) {
        EXPECT_GT(t.frames[k].angle, t.frames[k - 1].angle) << t.id;
      }
      ASSERT_TRUE(t.frames[k].bbox.has_value());
      const cv::Rect b = *t.frames[k].bbox;
      EXPECT_GE(b.width, 4);
      EXPECT_GE(b.height, 4);
      EXPECT_LE(b.width, 40) << "the object should not fill the 48 px image";
      EXPECT_TRUE((b & cv::Rect(0, 0, 48, 48)) == b);
    }
    auto img = LoadFrameImage(*ds, t.frames[0]);
    ASSERT_TRUE(img.ok());
    EXPECT_EQ(img->size(), cv::Size(48, 48));
  }
  for (int l = 0; l < 3; ++l) {
    for (int arm = 0; arm < 2; ++arm) {
      EXPECT_EQ(train[l][arm], 2);
      EXPECT_EQ(test[l][arm], 1);
    }
  }
}

TEST_F(ProceduralTest, ViewsChangeWithTheWristAngleAndRenderDeterministically) {
  const ProceduralView v0 = RenderProceduralObject(3, 4, 2, 0.0, 0.0, 96);
  const ProceduralView v0b = RenderProceduralObject(3, 4, 2, 0.0, 0.0, 96);
  const ProceduralView v90 = RenderProceduralObject(3, 4, 2, std::numbers::pi / 2, 0.0, 96);
  EXPECT_EQ(cv::norm(v0.bgr, v0b.bgr, cv::NORM_L1), 0.0);
  EXPECT_GT(cv::countNonZero(v0.mask), 96 * 96 / 20);     // a visible object...
  EXPECT_LT(cv::countNonZero(v0.mask), 96 * 96 * 3 / 4);  // ...that leaves background
  cv::Mat diff;
  cv::absdiff(v0.bgr, v90.bgr, diff);
  cv::cvtColor(diff, diff, cv::COLOR_BGR2GRAY);
  EXPECT_GT(cv::countNonZero(diff > 30), 96 * 96 / 50);  // a quarter turn shows another side
}

// Family members (objects 2k and 2k+1) differ only by features on their front:
// seen from behind (yaw pi) they render identically, from the front they
// differ. This is what makes a single view ambiguous and a wrist move useful.
TEST_F(ProceduralTest, FamilyMembersLookAlikeFromBehindOnly) {
  for (uint64_t seed = 1; seed <= 6; ++seed) {
    const ProceduralView a_back = RenderProceduralObject(seed, 0, 2, std::numbers::pi, 0.0, 96);
    const ProceduralView b_back = RenderProceduralObject(seed, 1, 2, std::numbers::pi, 0.0, 96);
    EXPECT_EQ(cv::norm(a_back.bgr, b_back.bgr, cv::NORM_L1), 0.0) << "seed " << seed;
    const ProceduralView a_front = RenderProceduralObject(seed, 0, 2, 0.0, 0.0, 96);
    const ProceduralView b_front = RenderProceduralObject(seed, 1, 2, 0.0, 0.0, 96);
    EXPECT_GT(cv::norm(a_front.bgr, b_front.bgr, cv::NORM_L1), 96 * 20.0) << "seed " << seed;
    // Another family differs from behind too.
    const ProceduralView c_back = RenderProceduralObject(seed, 2, 2, std::numbers::pi, 0.0, 96);
    EXPECT_GT(cv::norm(a_back.bgr, c_back.bgr, cv::NORM_L1), 96 * 20.0) << "seed " << seed;
  }
}

TEST_F(ProceduralTest, RejectsOptionsOutOfRangeNamingTheField) {
  ProceduralOptions o = Small("a", 1);
  o.num_objects = 1;
  auto st = BuildProceduralDataset(o).status();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("objects = 1 must be in [2, 200]"));
  o = Small("a", 1);
  o.frames = 1;
  st = BuildProceduralDataset(o).status();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("frames = 1 must be in [2, 400]"));
  o = Small("a", 1);
  o.occluder_max = 0.1;  // below occluder_min
  EXPECT_THAT(BuildProceduralDataset(o).status().message(), HasSubstr("occluder_max = 0.1"));
  EXPECT_FALSE(fs::exists(root_ / "a" / "tracks.json"));
}

}  // namespace
}  // namespace rubi::aor::learn
