// The dissertation's classic identity descriptor (chapters 2-3): a Gaussian pyramid (scale step
// 1.2) of the aligned grey face, uniform LBP histograms on overlapping patches of every level,
// concatenated.
//
// Contract:
// - LbpCode: 8 neighbours at radius 1, clockwise from the top-left, bit set when neighbour >=
//   centre (bit 0 = top-left ... bit 7 = left).
// - Uniform mapping: the 58 codes with at most 2 circular 0/1 transitions get bins 0..57 in
//   increasing code order; every other code goes to bin 58 (59 bins).
// - Each patch histogram is L1-normalised, then square-rooted (Hellinger), so the concatenated
//   vector has unit L2 norm per patch; the whole vector is finally scaled to unit L2 norm.
// - ClassicEmbed takes any 8-bit image (grey or BGR) that is already the aligned face, resizes it
//   to kClassicFaceSize and returns ClassicFeatureLength() values; deterministic.
#ifndef RUBI_MODELS_FACES_CLASSIC_FEATURES_H_
#define RUBI_MODELS_FACES_CLASSIC_FEATURES_H_

#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

namespace rubi::faces {

inline constexpr int kLbpBins = 59;
inline constexpr int kClassicFaceSize = 64;  // aligned face side fed to the pyramid
inline constexpr int kClassicLevels = 5;
inline constexpr double kClassicScale = 1.2;
inline constexpr int kClassicPatch = 16;
inline constexpr int kClassicStride = 8;

// Code -> uniform bin (0..58).
const std::array<uint8_t, 256>& UniformLbpTable();

// The code of the centre of the 3x3 neighbourhood at (x, y) of a CV_8UC1 image.
uint8_t LbpCode(const cv::Mat& grey, int x, int y);

// CV_8UC1 (rows-2) x (cols-2) of uniform bins for every interior pixel.
cv::Mat UniformLbpImage(const cv::Mat& grey);

// 59-bin counts of a region of a bin image (not normalised).
std::array<float, kLbpBins> LbpHistogram(const cv::Mat& bins);

// Level 0 is `grey`; level k+1 is level k blurred and shrunk by `scale` (rounded sizes).
std::vector<cv::Mat> GaussianPyramid(const cv::Mat& grey, int levels, double scale);

int ClassicFeatureLength();
std::vector<float> ClassicEmbed(const cv::Mat& aligned_face);

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_CLASSIC_FEATURES_H_
