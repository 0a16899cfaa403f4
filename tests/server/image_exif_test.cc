// EXIF orientation, applied on purpose (server/image_decode.h): JPEGs built
// here with an APP1 "Exif" segment written byte by byte (a TIFF header in
// either byte order, IFD0 with tag 0x0112) decode to the image as it is
// meant to be seen, for all eight orientations, and the orientation used is
// reported. Through rubid (face-api weights installed): a phone photo stored
// sideways with orientation 6 is analysed upright (FrameAnalysis.width /
// height swapped, exif_orientation = 6) and enrols
// (Person.exif_orientations = [6]).
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "server/image_decode.h"
#include "tests/server/face_test_util.h"

namespace rubi {
namespace {

// An APP1 segment holding only the orientation tag.
std::string ExifApp1(uint16_t orientation, bool little_endian) {
  std::string tiff;
  auto u16 = [&](uint16_t v) {
    if (little_endian) {
      tiff += static_cast<char>(v & 0xFF);
      tiff += static_cast<char>(v >> 8);
    } else {
      tiff += static_cast<char>(v >> 8);
      tiff += static_cast<char>(v & 0xFF);
    }
  };
  auto u32 = [&](uint32_t v) {
    if (little_endian) {
      u16(static_cast<uint16_t>(v & 0xFFFF));
      u16(static_cast<uint16_t>(v >> 16));
    } else {
      u16(static_cast<uint16_t>(v >> 16));
      u16(static_cast<uint16_t>(v & 0xFFFF));
    }
  };
  tiff += little_endian ? "II" : "MM";
  u16(42);
  u32(8);       // IFD0 right after the header
  u16(1);       // one entry
  u16(0x0112);  // Orientation
  u16(3);       // SHORT
  u32(1);       // one value
  u16(orientation);
  u16(0);  // value field padding
  u32(0);  // no next IFD
  std::string payload = std::string("Exif\0\0", 6) + tiff;
  const size_t len = payload.size() + 2;
  std::string seg = "\xFF\xE1";
  seg += static_cast<char>(len >> 8);
  seg += static_cast<char>(len & 0xFF);
  return seg + payload;
}

// `m` as a JPEG with the EXIF segment right after SOI.
std::string JpegWithOrientation(const cv::Mat& m, uint16_t orientation, bool little_endian) {
  std::vector<uchar> buf;
  EXPECT_TRUE(cv::imencode(".jpg", m, buf, {cv::IMWRITE_JPEG_QUALITY, 95}));
  std::string jpeg(buf.begin(), buf.end());
  return jpeg.substr(0, 2) + ExifApp1(orientation, little_endian) + jpeg.substr(2);
}

// 40 x 30 grey with a red 10 x 10 square at the stored top-left corner.
cv::Mat Marked() {
  cv::Mat m(30, 40, CV_8UC3, cv::Scalar(128, 128, 128));
  m(cv::Rect(0, 0, 10, 10)).setTo(cv::Scalar(0, 0, 255));
  return m;
}

bool RedAt(const cv::Mat& m, int x, int y) {
  const cv::Vec3b p = m.at<cv::Vec3b>(y, x);
  return p[2] > 180 && p[1] < 90 && p[0] < 90;
}

TEST(ImageExifTest, EveryOrientationIsAppliedAndReported) {
  struct Want {
    uint16_t orientation;
    int width, height;
    // Where the stored top-left corner is seen: 0 left/top, 1 right/bottom.
    int corner_x, corner_y;
  };
  const Want wants[] = {{1, 40, 30, 0, 0}, {2, 40, 30, 1, 0}, {3, 40, 30, 1, 1}, {4, 40, 30, 0, 1},
                        {5, 30, 40, 0, 0}, {6, 30, 40, 1, 0}, {7, 30, 40, 1, 1}, {8, 30, 40, 0, 1}};
  for (bool little : {false, true}) {
    for (const Want& w : wants) {
      SCOPED_TRACE(::testing::Message()
                   << "orientation " << w.orientation << (little ? " II" : " MM"));
      v1::Image img;
      img.set_encoded(JpegWithOrientation(Marked(), w.orientation, little));
      auto header = server::ParseImageHeader(img.encoded());
      ASSERT_TRUE(header.ok()) << header.status();
      EXPECT_EQ(header->orientation, w.orientation);
      EXPECT_EQ(header->width, 40u);  // the stored size
      uint32_t used = 0;
      auto m = server::DecodeImage(img, 1 << 20, "frame.image", &used);
      ASSERT_TRUE(m.ok()) << m.status();
      EXPECT_EQ(used, w.orientation);
      EXPECT_EQ(m->cols, w.width);
      EXPECT_EQ(m->rows, w.height);
      const int x = w.corner_x ? m->cols - 3 : 2;
      const int y = w.corner_y ? m->rows - 3 : 2;
      EXPECT_TRUE(RedAt(*m, x, y)) << "the marked corner is not at (" << x << ", " << y << ")";
      // ... and only there.
      const int ox = w.corner_x ? 2 : m->cols - 3;
      const int oy = w.corner_y ? 2 : m->rows - 3;
      EXPECT_FALSE(RedAt(*m, ox, oy));
    }
  }
}

TEST(ImageExifTest, NoOrInvalidTagMeansAsStored) {
  std::vector<uchar> buf;
  cv::imencode(".jpg", Marked(), buf);
  v1::Image plain;
  plain.set_encoded(std::string(buf.begin(), buf.end()));
  uint32_t used = 0;
  auto m = server::DecodeImage(plain, 1 << 20, "frame.image", &used);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(used, 1u);
  EXPECT_EQ(m->cols, 40);
  // Orientation 9 does not exist: ignored, not refused.
  v1::Image bad;
  bad.set_encoded(JpegWithOrientation(Marked(), 9, false));
  m = server::DecodeImage(bad, 1 << 20, "frame.image", &used);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(used, 1u);
  EXPECT_TRUE(RedAt(*m, 2, 2));
  // A truncated EXIF segment (IFD0 offset past its end) is ignored too.
  std::string jpeg = JpegWithOrientation(Marked(), 6, false);
  jpeg[2 + 4 + 6 + 7] = 0x7F;  // IFD0 offset's low byte: far outside the segment
  v1::Image cut;
  cut.set_encoded(jpeg);
  m = server::DecodeImage(cut, 1 << 20, "frame.image", &used);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(used, 1u);
  // Raw frames have no EXIF.
  v1::Image raw = testing::Raw(Marked());
  m = server::DecodeImage(raw, 1 << 20, "frame.image", &used);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(used, 1u);
}

// The pixel limit is checked from the header before decoding whatever the
// orientation says.
TEST(ImageExifTest, PixelLimitHoldsForRotatedImages) {
  v1::Image img;
  img.set_encoded(JpegWithOrientation(Marked(), 6, false));
  auto m = server::DecodeImage(img, 40 * 30 - 1, "frame.image");
  EXPECT_EQ(m.status().code(), absl::StatusCode::kResourceExhausted);
}

class ExifThroughRubidTest : public testing::SharedFaceServerTest {};

// A face photo stored sideways (as a phone held upright stores it) with
// orientation 6: analysed and enrolled upright.
TEST_F(ExifThroughRubidTest, SidewaysPhonePhotoIsAnalysedUpright) {
  if (!Ready()) return;
  const cv::Mat upright = cv::imread((testing::DemoDir() / "sample1.jpg").string());
  ASSERT_FALSE(upright.empty());
  cv::Mat stored;
  cv::rotate(upright, stored, cv::ROTATE_90_COUNTERCLOCKWISE);  // what the sensor wrote
  const std::string jpeg = JpegWithOrientation(stored, 6, false);
  auto channel = testing::Channel(server_->port());

  auto perception = v1::Perception::NewStub(channel);
  grpc::ClientContext ctx;
  v1::FrameAnalysis analysis;
  grpc::Status s = perception->AnalyzeFrame(
      &ctx, testing::MakeFrame(testing::Encoded(jpeg), "exif-room"), &analysis);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(analysis.exif_orientation(), 6u);
  EXPECT_EQ(analysis.width(), static_cast<uint32_t>(upright.cols));
  EXPECT_EQ(analysis.height(), static_cast<uint32_t>(upright.rows));
  EXPECT_GE(analysis.faces_size(), 1);

  // The same photo, upright and untagged: the same faces, orientation 1.
  std::vector<uchar> buf;
  cv::imencode(".jpg", upright, buf, {cv::IMWRITE_JPEG_QUALITY, 95});
  grpc::ClientContext ctx2;
  v1::FrameAnalysis plain;
  s = perception->AnalyzeFrame(
      &ctx2, testing::MakeFrame(testing::Encoded(std::string(buf.begin(), buf.end())), "exif-room"),
      &plain);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(plain.exif_orientation(), 1u);
  EXPECT_EQ(plain.faces_size(), analysis.faces_size());

  auto people = v1::People::NewStub(channel);
  // sample1.jpg has one face per the demo; enrol from the tagged copy.
  if (analysis.faces_size() == 1) {
    v1::EnrollPersonRequest req;
    req.set_classroom_id("exif-room");
    req.set_name("Sideways");
    req.set_role(v1::ROLE_TODDLER);
    *req.add_images()->mutable_image() = testing::Encoded(jpeg);
    grpc::ClientContext ectx;
    v1::Person person;
    s = people->EnrollPerson(&ectx, req, &person);
    ASSERT_TRUE(s.ok()) << s.error_message();
    ASSERT_EQ(person.exif_orientations_size(), 1);
    EXPECT_EQ(person.exif_orientations(0), 6u);
  }
}

}  // namespace
}  // namespace rubi
