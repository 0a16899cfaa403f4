#include <cstdio>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/core.hpp>
#include "models/faces/face_geometry.h"
#include "models/faces/faceapi_nets.h"
#include "models/faces/identity.h"
#include "models/faces/pipeline.h"
using namespace rubi::faces;
int main() {
  cv::setNumThreads(1);
  const std::string fa = "var/models/face-api";
  auto lm = FaceLandmark68Net::Create(fa).value();
  auto rec = FaceRecognitionNet::Create(fa).value();
  // variants: 0 clip box, 1 padded box (no clip, black), 2 padded box replicate, 3 flip-avg of 0, 4 box scaled 1.1
  const int V = 5;
  std::vector<std::vector<std::vector<float>>> f(V);
  std::vector<std::string> who; std::vector<int> tag;
  for (int s = 1; s <= 40; ++s) for (int i = 1; i <= 10; ++i) {
    cv::Mat m = cv::imread("/work/shared/data/faces/orl/s" + std::to_string(s) + "/" + std::to_string(i) + ".pgm", cv::IMREAD_COLOR);
    auto pts = LandmarksInFrame(*lm, m, cv::Rect2f(0, 0, m.cols, m.rows)).value();
    cv::Rect2f b = DlibAlignBox(pts);
    auto desc = [&](const cv::Mat& c) { auto d = rec->RunBgr(c).value(); return std::vector<float>(d.begin(), d.end()); };
    f[0].push_back(desc(CropBox(m, b)));
    auto warp = [&](cv::Rect2f bb, int border) { cv::Mat M = (cv::Mat_<double>(2,3) << 150.0/bb.width, 0, -bb.x*150.0/bb.width, 0, 150.0/bb.height, -bb.y*150.0/bb.height); cv::Mat o; cv::warpAffine(m, o, M, cv::Size(150,150), cv::INTER_LINEAR, border, cv::Scalar::all(0)); return o; };
    f[1].push_back(desc(warp(b, cv::BORDER_CONSTANT)));
    f[2].push_back(desc(warp(b, cv::BORDER_REPLICATE)));
    cv::Mat c = CropBox(m, b), fl; cv::flip(c, fl, 1);
    auto a = desc(c), bf = desc(fl); for (int k = 0; k < 128; ++k) a[k] = (a[k] + bf[k]) / 2; f[3].push_back(a);
    cv::Rect2f b2(b.x - 0.05f*b.width, b.y - 0.05f*b.height, b.width*1.1f, b.height*1.1f);
    f[4].push_back(desc(warp(b2, cv::BORDER_REPLICATE)));
    who.push_back("s" + std::to_string(s)); tag.push_back(i);
  }
  for (int v = 0; v < V; ++v) {
    for (int norm = 0; norm < 2; ++norm) {
      auto F = f[v];
      if (norm) for (auto& x : F) { double n = 0; for (float y : x) n += y*y; n = std::sqrt(n); for (float& y : x) y /= n; }
      std::vector<LabelledFeature> tr; for (size_t i = 0; i < F.size(); ++i) if (tag[i] <= 5) tr.push_back({who[i], F[i]});
      IdentityTrainOptions o; o.threshold_override = std::numeric_limits<float>::infinity();
      auto clf = TrainIdentityClassifier(IdentityPipeline::kDeep, tr, o).value();
      int ok = 0, nn_ok = 0, n = 0;
      for (size_t i = 0; i < F.size(); ++i) if (tag[i] > 5) {
        ++n; ok += clf->Classify(F[i]).person_id == who[i];
        double best = 1e9; std::string bw;
        for (auto& t : tr) { double d = 0; for (int k = 0; k < 128; ++k) d += (t.feature[k]-F[i][k])*(t.feature[k]-F[i][k]); if (d < best) best = d, bw = t.person_id; }
        nn_ok += bw == who[i];
      }
      // LR on descriptors via classic? use Pca+softmax directly
      std::printf("variant %d norm %d: mean %.1f%% 1nn %.1f%%\n", v, norm, 100.0*ok/n, 100.0*nn_ok/n);
    }
  }
}
