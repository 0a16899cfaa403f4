// Track datasets (reader errors), the COIL-20 adapter's determinism and the
// image observation runtime's files.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/aor_learn/coil.h"
#include "models/aor_learn/dataset.h"
#include "models/aor_learn/eval.h"
#include "models/aor_learn/observation.h"
#include "opencv2/imgcodecs.hpp"

namespace rubi::aor::learn {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

class DatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("rubi_aor_ds_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
            "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "img");
    cv::Mat img(32, 32, CV_8UC3, cv::Scalar(10, 100, 200));
    for (const char* n : {"a0", "a1", "b0", "b1"})
      cv::imwrite((dir_ / "img" / (std::string(n) + ".png")).string(), img);
  }
  void TearDown() override { fs::remove_all(dir_); }
  void Write(const std::string& tracks) {
    std::ofstream(dir_ / "tracks.json")
        << R"({"labels": ["a", "b"], "tracks": [)" << tracks << "]}";
  }
  static std::string Track(const std::string& id, const std::string& label,
                           const std::string& split, const std::string& frames) {
    return R"({"id": ")" + id + R"(", "label": ")" + label + R"(", "arm": "left", "split": ")" +
           split + R"(", "frames": [)" + frames + "]}";
  }
  static std::string Frames(const std::string& prefix) {
    return R"({"image": "img/)" + prefix + R"(0.png", "angle": 1.0, "bbox": [2, 2, 20, 20]},
              {"image": "img/)" +
           prefix + R"(1.png", "angle": 0.5})";
  }
  fs::path dir_;
};

TEST_F(DatasetTest, ReadsAValidDatasetSortedByAngle) {
  Write(Track("ta", "a", "train", Frames("a")) + "," + Track("tb", "b", "test", Frames("b")) + "," +
        Track("tb2", "b", "train", Frames("b")));
  auto ds = ReadTrackDataset(dir_);
  ASSERT_TRUE(ds.ok()) << ds.status();
  ASSERT_EQ(ds->tracks.size(), 3u);
  EXPECT_EQ(ds->tracks[0].frames[0].angle, 0.5);  // sorted
  EXPECT_EQ(ds->tracks[0].frames[1].bbox->width, 20);
  EXPECT_EQ(ds->tracks[1].split, Split::kTest);
  EXPECT_EQ(ds->tracks[1].label, 1);
  EXPECT_EQ(ds->tracks[0].NearestFrame(0.8), 1u);
}

TEST_F(DatasetTest, MissingImageNamesTheFile) {
  fs::remove(dir_ / "img" / "b1.png");
  Write(Track("ta", "a", "train", Frames("a")) + "," + Track("tb", "b", "train", Frames("b")) +
        "," + Track("tt", "a", "test", Frames("a")));
  auto ds = ReadTrackDataset(dir_);
  EXPECT_EQ(ds.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(ds.status().message(), HasSubstr("b1.png"));
  EXPECT_THAT(ds.status().message(), HasSubstr("track 'tb'"));
}

TEST_F(DatasetTest, CorruptImageIsDataLossNamingTheFile) {
  std::ofstream(dir_ / "img" / "a1.png") << "not a png";
  Write(Track("ta", "a", "train", Frames("a")) + "," + Track("tt", "a", "test", Frames("a")));
  auto ds = ReadTrackDataset(dir_);
  EXPECT_EQ(ds.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(ds.status().message(), HasSubstr("a1.png"));
}

TEST_F(DatasetTest, EmptyAndOneFrameTracksAreRejected) {
  Write(Track("ta", "a", "train", ""));
  auto ds = ReadTrackDataset(dir_);
  EXPECT_EQ(ds.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(ds.status().message(), HasSubstr("track 'ta' is empty"));
  Write(Track("ta", "a", "train", R"({"image": "img/a0.png", "angle": 1.0})"));
  ds = ReadTrackDataset(dir_);
  EXPECT_THAT(ds.status().message(), HasSubstr("track 'ta' has one frame"));
}

TEST_F(DatasetTest, TestLabelAbsentFromTrainingIsRejected) {
  Write(Track("ta", "a", "train", Frames("a")) + "," + Track("tb", "b", "test", Frames("b")));
  auto ds = ReadTrackDataset(dir_);
  EXPECT_EQ(ds.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(ds.status().message(), HasSubstr("label 'b' which no training track has"));
}

TEST_F(DatasetTest, AngleOutsideTheArmRangeIsRejected) {
  Write(Track("ta", "a", "train", R"({"image": "img/a0.png", "angle": 4.0},
                                     {"image": "img/a1.png", "angle": 1.0})"));
  auto ds = ReadTrackDataset(dir_);
  EXPECT_THAT(ds.status().message(), HasSubstr("track 'ta' frame 0: angle 4"));
}

TEST(CoilTest, SameSeedGivesIdenticalImagesOtherSeedDiffers) {
  const fs::path coil = fs::path(RUBI_SHARED_DIR) / "data/objects/coil20";
  if (!fs::exists(coil / "obj1__0.png")) GTEST_SKIP() << "COIL-20 not found under " << coil;
  CoilOptions o;
  o.coil_dir = coil;
  o.num_objects = 2;
  o.train_grasps = 1;
  o.test_grasps = 1;
  const fs::path base = fs::temp_directory_path() / "rubi_coil_det";
  fs::remove_all(base);
  o.out_dir = base / "a";
  auto a = BuildCoilDataset(o);
  ASSERT_TRUE(a.ok()) << a.status();
  o.out_dir = base / "b";
  ASSERT_TRUE(BuildCoilDataset(o).ok());
  o.out_dir = base / "c";
  o.seed = 2;
  ASSERT_TRUE(BuildCoilDataset(o).ok());
  ASSERT_EQ(a->tracks.size(), 8u);  // 2 objects x 2 arms x (1 train + 1 test)
  // Rotated grasps (the default): 18 frames 10 degrees of the object apart over [0, pi].
  ASSERT_EQ(a->tracks[0].frames.size(), 18u);
  EXPECT_NEAR(a->tracks[0].frames[1].angle, 3.14159265358979323846 / 17, 1e-9);
  EXPECT_NEAR(a->tracks[0].frames[17].angle, 3.14159265358979323846, 1e-9);
  auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  const std::string f = a->tracks[3].frames[7].image;
  EXPECT_EQ(bytes(base / "a" / f), bytes(base / "b" / f));
  EXPECT_NE(bytes(base / "a" / f), bytes(base / "c" / f));
  // Test tracks show the other half of the turntable, and the dataset reads back.
  EXPECT_EQ(a->tracks[1].split, Split::kTest);
  auto back = ReadTrackDataset(base / "a");
  ASSERT_TRUE(back.ok()) << back.status();
  // The gripper covers most of the object at the range ends, little mid-range.
  EXPECT_DOUBLE_EQ(OccluderFraction(o, 0.0), o.occluder_max);
  EXPECT_DOUBLE_EQ(OccluderFraction(o, 3.14159265358979323846 / 2), o.occluder_min);
  fs::remove_all(base);
}

TEST(CoilTest, TestSweepsNeverShowATrainingView) {
  CoilOptions o;
  cv::RNG rng(7);
  std::set<int> train_views, test_views, first_views;
  for (int g = 0; g < 200; ++g) {
    for (Split split : {Split::kTrain, Split::kTest}) {
      const CoilSweep s = DrawCoilSweep(o, split, rng);
      ASSERT_EQ(s.frames, 18);
      ASSERT_EQ(s.step, 2);
      ASSERT_GE(s.first_view, 0);
      ASSERT_LT(s.first_view, 72);
      first_views.insert(s.first_view);
      for (int k = 0; k < s.frames; ++k)
        (split == Split::kTrain ? train_views : test_views).insert((s.first_view + 2 * k) % 72);
    }
  }
  // Grasps start anywhere (every even and odd view), and the two sets are disjoint halves.
  EXPECT_EQ(first_views.size(), 72u);
  EXPECT_EQ(train_views.size(), 36u);
  EXPECT_EQ(test_views.size(), 36u);
  for (int v : test_views) EXPECT_EQ(train_views.count(v), 0u) << "view " << v;
  // The angular-range split: every grasp sweeps its half, 36 frames, without drawing.
  o.split = CoilSplit::kAngularRange;
  cv::RNG untouched(7), before(7);
  const CoilSweep tr = DrawCoilSweep(o, Split::kTrain, untouched);
  const CoilSweep te = DrawCoilSweep(o, Split::kTest, untouched);
  EXPECT_EQ(tr.first_view, 0);
  EXPECT_EQ(te.first_view, 36);
  EXPECT_EQ(tr.frames, 36);
  EXPECT_EQ(tr.step, 1);
  EXPECT_EQ(untouched.next(), before.next());
}

TEST(ObservationRuntimeTest, SavedClassifierReproducesInMemoryBeliefs) {
  cv::Mat img(80, 80, CV_8UC3);
  cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(255));
  auto f = ImageFeatures(img, cv::Rect(5, 5, 60, 60));
  ASSERT_TRUE(f.ok()) << f.status();
  const int D = static_cast<int>(f->size());
  ObservationClassifier c;
  c.labels = {"x", "y", "z"};
  c.pca.mean = Eigen::VectorXf::Random(D).cwiseAbs() * 0.1f;
  c.pca.projection = Eigen::MatrixXf::Random(4, D);
  c.lr.weight = Eigen::MatrixXf::Random(3, 4);
  c.lr.bias = Eigen::VectorXf::Random(3);
  c.temperature = 1.7;
  c.class_mass.resize(3);
  c.class_mass << 10, 20, 30;
  const fs::path dir = fs::temp_directory_path() / "rubi_obs_rt";
  fs::remove_all(dir);
  fs::create_directories(dir);
  ASSERT_TRUE(SaveObservationClassifier(c, dir).ok());
  auto rt = ObservationModelRuntime::Create(dir);
  ASSERT_TRUE(rt.ok()) << rt.status();
  auto b = (*rt)->BeliefFromImage(img, cv::Rect(5, 5, 60, 60));
  ASSERT_TRUE(b.ok()) << b.status();
  const Eigen::MatrixXf want = c.Beliefs(f->transpose());
  ASSERT_EQ(b->size(), 3u);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR((*b)[k], want(0, k), 1e-5);
  EXPECT_NEAR((*b)[0] + (*b)[1] + (*b)[2], 1.0, 1e-5);
  // A box off the image is rejected with the sizes in the message.
  auto off = (*rt)->BeliefFromImage(img, cv::Rect(100, 100, 10, 10));
  EXPECT_EQ(off.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(off.status().message(), HasSubstr("80x80"));
  fs::remove_all(dir);
  EXPECT_EQ(ObservationModelRuntime::Create(dir).status().code(), absl::StatusCode::kNotFound);
}

EvalResult Result(std::string name, int arm, std::vector<double> mean) {
  EvalResult r;
  r.name = std::move(name);
  r.arm = arm;
  r.mean = mean;
  r.std.assign(mean.size(), 0.0);
  r.seeds = 1;
  r.starts = 10;
  return r;
}

TEST(AggregateOverRunsTest, MeanAndSampleStdOverTrainingRuns) {
  // Run means 0.5 / 0.7 -> mean 0.6, std sqrt(2 * 0.01 / 1) = 0.1414; the
  // right-arm row is matched by arm, not by position.
  const std::vector<std::vector<EvalResult>> runs = {
      {Result("lstm", 0, {0.5, 0.6}), Result("lstm", 1, {0.2, 0.4})},
      {Result("lstm", 1, {0.4, 0.4}), Result("lstm", 0, {0.7, 0.6})}};
  absl::StatusOr<std::vector<EvalResult>> agg = AggregateOverRuns(runs);
  ASSERT_TRUE(agg.ok()) << agg.status();
  ASSERT_EQ(agg->size(), 2u);
  EXPECT_EQ((*agg)[0].seeds, 2);
  EXPECT_NEAR((*agg)[0].mean[0], 0.6, 1e-12);
  EXPECT_NEAR((*agg)[0].std[0], std::sqrt(0.02), 1e-12);
  EXPECT_NEAR((*agg)[0].std[1], 0.0, 1e-12);
  EXPECT_EQ((*agg)[1].arm, 1);
  EXPECT_NEAR((*agg)[1].mean[0], 0.3, 1e-12);
  EXPECT_NEAR((*agg)[1].std[0], std::sqrt(0.02), 1e-12);
}

TEST(AggregateOverRunsTest, ARowMissingFromARunIsAnError) {
  const std::vector<std::vector<EvalResult>> runs = {{Result("dql", 0, {0.5})},
                                                     {Result("lstm", 0, {0.5})}};
  absl::StatusOr<std::vector<EvalResult>> agg = AggregateOverRuns(runs);
  EXPECT_EQ(agg.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(agg.status().message()), ::testing::HasSubstr("run 2 has no row 'dql'"));
  EXPECT_EQ(AggregateOverRuns({}).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(ResultsFilesTest, CsvQuotesNamesWithCommasAndMarkdownSharesActions) {
  EvalResult dr = Result("random DR (Dirichlet, revisits)", 1, {0.5, 0.625});
  dr.action_share = {{0.25, 0.75}};
  const fs::path csv = fs::temp_directory_path() / "rubi_results_quoting.csv";
  ASSERT_TRUE(WriteResultsCsv({Result("lstm", 0, {0.5}), dr}, csv).ok());
  std::ifstream in(csv);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  fs::remove(csv);
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines[1], "lstm,left,0,0.5000,0.0000,1,10");
  EXPECT_EQ(lines[3], "\"random DR (Dirichlet, revisits)\",right,1,0.6250,0.0000,1,10");
  // Rows without shares (not run through Episode) are left out of the table.
  ActionSet two;
  two.values = {0.0, 1.5};
  const std::string md = ActionShareMarkdown({Result("lstm", 0, {0.5}), dr}, two, 1);
  EXPECT_EQ(md,
            "\n**right arm**\n\n| policy | 1: 0.00 | 1: 1.50 |\n|---|---|---|\n"
            "| random DR (Dirichlet, revisits) | 25% | 75% |\n");
}

}  // namespace
}  // namespace rubi::aor::learn
