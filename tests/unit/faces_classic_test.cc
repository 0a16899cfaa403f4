// The classic identity descriptor (models/faces/classic_features.h): LBP codes and uniform bins
// on hand-made pixels, pyramid sizes, descriptor length and normalisation.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>

#include "models/faces/classic_features.h"

namespace rubi::faces {
namespace {

TEST(Lbp, CodeOfHandMadePatch) {
  // Neighbours clockwise from the top-left: 10 20 30 / 40 [25] 50 / 60 5 25.
  // >= 25: top-left 10 no (bit0), top 20 no (1), top-right 30 yes (2), right 50 yes (3),
  // bottom-right 25 yes (4), bottom 5 no (5), bottom-left 60 yes (6), left 40 yes (7).
  const cv::Mat g = (cv::Mat_<uint8_t>(3, 3) << 10, 20, 30, 40, 25, 50, 60, 5, 25);
  EXPECT_EQ(LbpCode(g, 1, 1), 0b11011100);
}

TEST(Lbp, UniformTableHas58UniformCodes) {
  const auto& t = UniformLbpTable();
  EXPECT_EQ(t[0], 0);            // 00000000: first uniform code
  EXPECT_EQ(t[1], 1);            // 00000001
  EXPECT_EQ(t[2], 2);            // 00000010
  EXPECT_EQ(t[3], 3);            // 00000011
  EXPECT_EQ(t[5], 58);           // 00000101: 4 transitions
  EXPECT_EQ(t[255], 57);         // the last uniform code
  EXPECT_EQ(t[0b11011100], 58);  // the patch above: 4 transitions
  int uniform = 0;
  for (int c = 0; c < 256; ++c) uniform += t[c] < 58;
  EXPECT_EQ(uniform, 58);
}

TEST(Lbp, HistogramOfHandMadeImage) {
  // 4x3 image: two interior pixels. (1,1): centre 5, all neighbours 9 -> code 255 -> bin 57.
  // (2,1): centre 9, neighbours 9,9,9 / 5,[9],0 ... -> see below.
  const cv::Mat g = (cv::Mat_<uint8_t>(3, 4) << 9, 9, 9, 9, 9, 5, 9, 0, 9, 9, 9, 9);
  const cv::Mat bins = UniformLbpImage(g);
  ASSERT_EQ(bins.rows, 1);
  ASSERT_EQ(bins.cols, 2);
  EXPECT_EQ(bins.at<uint8_t>(0, 0), 57);
  // (2,1), centre 9: tl 9 y, t 9 y, tr 9 y, r 0 n, br 9 y, b 9 y, bl 9 y, l 5 n = 0b01110111,
  // 4 transitions -> non-uniform bin 58.
  EXPECT_EQ(LbpCode(g, 2, 1), 0b01110111);
  EXPECT_EQ(bins.at<uint8_t>(0, 1), 58);
  const auto h = LbpHistogram(bins);
  EXPECT_EQ(h[57], 1.0f);
  EXPECT_EQ(h[58], 1.0f);
  float total = 0;
  for (float v : h) total += v;
  EXPECT_EQ(total, 2.0f);
}

TEST(Pyramid, SizesShrinkBy1Point2) {
  const cv::Mat g(64, 64, CV_8UC1, cv::Scalar(100));
  const auto pyr = GaussianPyramid(g, 5, 1.2);
  ASSERT_EQ(pyr.size(), 5u);
  const int expected[] = {64, 53, 44, 37, 31};  // round(prev / 1.2)
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(pyr[i].cols, expected[i]) << "level " << i;
    EXPECT_EQ(pyr[i].rows, expected[i]) << "level " << i;
  }
  // Blurring a constant image leaves it constant.
  EXPECT_EQ(pyr[4].at<uint8_t>(15, 15), 100);
}

TEST(ClassicEmbed, LengthAndUnitNorm) {
  // LBP images 62, 51, 42, 35, 29 px -> 6x6, 5x5, 4x4, 3x3, 2x2 patches of 16 px, stride 8.
  EXPECT_EQ(ClassicFeatureLength(), (36 + 25 + 16 + 9 + 4) * 59);
  cv::Mat face(112, 92, CV_8UC1);
  cv::randu(face, 0, 255);
  const auto f = ClassicEmbed(face);
  ASSERT_EQ(static_cast<int>(f.size()), ClassicFeatureLength());
  double n = 0;
  for (float v : f) n += v * v;
  EXPECT_NEAR(n, 1.0, 1e-5);
  EXPECT_EQ(f, ClassicEmbed(face));  // deterministic
}

}  // namespace
}  // namespace rubi::faces
