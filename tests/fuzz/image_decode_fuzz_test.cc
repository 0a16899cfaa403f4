// Fuzzing server/image_decode.h with mutated JPEG and PNG files (encoded
// here by OpenCV from small synthetic images) and random raw frames. For
// every input: DecodeImage is OK (8-bit BGR of exactly the header's size,
// within the pixel limit) or INVALID_ARGUMENT / RESOURCE_EXHAUSTED with a
// message; ParseImageHeader is OK (non-zero size) or INVALID_ARGUMENT.
// Structure-aware cases rewrite the size fields of the JPEG SOF segment and
// the PNG IHDR chunk (with a valid CRC, so libpng believes them) and must be
// refused with RESOURCE_EXHAUSTED before decoding when above the limit.
#include <zlib.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gtest/gtest.h"
#include "server/image_decode.h"
#include "tests/fuzz/fuzz_util.h"

namespace rubi::fuzz {
namespace {

using absl::StatusCode;
using server::DecodeImage;
using server::ParseImageHeader;

cv::Mat Picture(int w, int h, int type) {
  cv::Mat m(h, w, type, cv::Scalar::all(40));
  cv::circle(m, {w / 2, h / 2}, std::min(w, h) / 3, cv::Scalar(200, 120, 30, 255), -1);
  cv::line(m, {0, 0}, {w - 1, h - 1}, cv::Scalar(10, 250, 90, 128), 2);
  return m;
}

std::string Encode(const std::string& ext, const cv::Mat& m, std::vector<int> params = {}) {
  std::vector<uchar> buf;
  EXPECT_TRUE(cv::imencode(ext, m, buf, params));
  return std::string(buf.begin(), buf.end());
}

struct Corpus {
  std::vector<std::string> jpegs, pngs, all;
};

const Corpus& Seeds() {
  static const Corpus* c = [] {
    auto* c = new Corpus;
    c->jpegs = {Encode(".jpg", Picture(32, 24, CV_8UC3), {cv::IMWRITE_JPEG_QUALITY, 90}),
                Encode(".jpg", Picture(17, 9, CV_8UC1)),
                Encode(".jpg", Picture(40, 30, CV_8UC3), {cv::IMWRITE_JPEG_PROGRESSIVE, 1}),
                Encode(".jpg", Picture(16, 16, CV_8UC3),
                       {cv::IMWRITE_JPEG_RST_INTERVAL, 1, cv::IMWRITE_JPEG_QUALITY, 30})};
    c->pngs = {Encode(".png", Picture(32, 24, CV_8UC3)), Encode(".png", Picture(13, 7, CV_8UC1)),
               Encode(".png", Picture(20, 20, CV_8UC4)), Encode(".png", Picture(9, 11, CV_16UC3)),
               Encode(".png", Picture(64, 2, CV_8UC3), {cv::IMWRITE_PNG_COMPRESSION, 0})};
    c->all = c->jpegs;
    c->all.insert(c->all.end(), c->pngs.begin(), c->pngs.end());
    return c;
  }();
  return *c;
}

const std::vector<std::string> kDictionary = {std::string("\xFF\xD9", 2),
                                              std::string("\xFF\xD8\xFF", 3),
                                              std::string("\xFF\xC0\x00\x11", 4),
                                              std::string("\xFF\xDA", 2),
                                              std::string("\xFF\xC4", 2),
                                              std::string("\xFF\xDD\x00\x04", 4),
                                              "IHDR",
                                              "IDAT",
                                              "IEND",
                                              "PLTE",
                                              "tRNS",
                                              std::string("\0\0\0\0", 4)};

// The offset of the first SOF segment's length field, or npos.
size_t FindSof(const std::string& j) {
  for (size_t i = 2; i + 9 < j.size(); ++i) {
    const auto m = static_cast<unsigned char>(j[i + 1]);
    if (static_cast<unsigned char>(j[i]) == 0xFF && (m == 0xC0 || m == 0xC1 || m == 0xC2)) {
      return i + 2;
    }
  }
  return std::string::npos;
}

void PutBe(std::string& s, size_t at, uint32_t v, int bytes) {
  for (int b = 0; b < bytes; ++b) s[at + b] = static_cast<char>(v >> (8 * (bytes - 1 - b)));
}

// Rewrites the IHDR size and keeps its CRC valid.
std::string PngWithSize(std::string png, uint32_t w, uint32_t h) {
  PutBe(png, 16, w, 4);
  PutBe(png, 20, h, 4);
  uLong crc = crc32(0L, reinterpret_cast<const Bytef*>(png.data() + 12), 17);
  PutBe(png, 29, static_cast<uint32_t>(crc), 4);
  return png;
}

std::string JpegWithSize(std::string jpeg, uint32_t w, uint32_t h) {
  const size_t at = FindSof(jpeg);
  if (at == std::string::npos) return jpeg;
  PutBe(jpeg, at + 3, h, 2);
  PutBe(jpeg, at + 5, w, 2);
  return jpeg;
}

v1::Image EncodedImage(std::string bytes) {
  v1::Image img;
  img.set_encoded(std::move(bytes));
  return img;
}

// The property every decode must satisfy.
void CheckDecode(const v1::Image& image, int64_t max_pixels) {
  absl::StatusOr<cv::Mat> m = DecodeImage(image, max_pixels, "frame.image");
  ASSERT_TRUE(
      StatusAllowed(m.status(), {StatusCode::kInvalidArgument, StatusCode::kResourceExhausted}))
      << HexPrefix(image.encoded());
  if (!m.ok()) {
    EXPECT_NE(m.status().message().find("frame.image"), std::string::npos)
        << "the message must name the field: " << m.status();
    return;
  }
  EXPECT_EQ(m->type(), CV_8UC3);
  EXPECT_LE(int64_t{m->cols} * m->rows, max_pixels);
  if (image.has_raw()) {
    EXPECT_EQ(static_cast<uint32_t>(m->cols), image.raw().width());
    EXPECT_EQ(static_cast<uint32_t>(m->rows), image.raw().height());
  } else {
    absl::StatusOr<server::ImageHeader> h = ParseImageHeader(image.encoded());
    ASSERT_TRUE(h.ok()) << h.status();
    EXPECT_EQ(static_cast<uint32_t>(m->cols), h->width);
    EXPECT_EQ(static_cast<uint32_t>(m->rows), h->height);
  }
}

TEST(ImageDecodeFuzz, SeedsDecodeToTheirSize) {
  for (const std::string& s : Seeds().all) {
    absl::StatusOr<cv::Mat> m = DecodeImage(EncodedImage(s), 1 << 20, "frame.image");
    ASSERT_TRUE(m.ok()) << m.status();
    EXPECT_EQ(m->type(), CV_8UC3);
  }
}

TEST(ImageDecodeFuzz, MutatedEncodedImages) {
  const Corpus& c = Seeds();
  ForEachIteration(Params(20000), [&](int, std::mt19937_64& rng) {
    std::string bytes = MutateBytes(rng, Pick(rng, c.all), c.all, kDictionary);
    // Most cut-off inputs stop at the trailer check; put the trailer back on
    // half of them so the decoders see the mutated body.
    if (Coin(rng) && bytes.size() > 8) {
      if (static_cast<unsigned char>(bytes[0]) == 0xFF) {
        bytes += "\xFF\xD9";
      } else {
        bytes += c.pngs[0].substr(c.pngs[0].size() - 12);
      }
    }
    const int64_t max_pixels = Coin(rng) ? 1 << 20 : 4096 * 4096;
    absl::StatusOr<server::ImageHeader> h = ParseImageHeader(bytes);
    ASSERT_TRUE(StatusAllowed(h.status(), {StatusCode::kInvalidArgument})) << HexPrefix(bytes);
    if (h.ok()) {
      EXPECT_GT(h->width, 0u);
      EXPECT_GT(h->height, 0u);
    }
    CheckDecode(EncodedImage(bytes), max_pixels);
  });
}

TEST(ImageDecodeFuzz, HeadersClaimingHugeOrOddSizes) {
  const Corpus& c = Seeds();
  const std::vector<uint32_t> sizes = {
      0,    1,     2,     3,     255,      1023,     1024,       1025,       4095,      4096,
      4097, 16384, 65535, 65536, 1u << 20, 1u << 24, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF};
  constexpr int64_t kMax = 1 << 20;
  ForEachIteration(Params(3000), [&](int, std::mt19937_64& rng) {
    const bool png = Coin(rng);
    uint32_t w = Pick(rng, sizes), h = Pick(rng, sizes);
    std::string bytes = png ? PngWithSize(Pick(rng, c.pngs), w, h)
                            : JpegWithSize(Pick(rng, c.jpegs), w & 0xFFFF, h & 0xFFFF);
    if (!png) {
      w &= 0xFFFF;
      h &= 0xFFFF;
    }
    if (Coin(rng, 0.3)) bytes = MutateBytes(rng, bytes, c.all, kDictionary);
    absl::StatusOr<cv::Mat> m = DecodeImage(EncodedImage(bytes), kMax, "frame.image");
    ASSERT_TRUE(
        StatusAllowed(m.status(), {StatusCode::kInvalidArgument, StatusCode::kResourceExhausted}))
        << HexPrefix(bytes);
    absl::StatusOr<server::ImageHeader> header = ParseImageHeader(bytes);
    if (header.ok() && uint64_t{header->width} * header->height > uint64_t{kMax}) {
      // Refused before any pixel buffer exists.
      EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted) << m.status();
    }
    if (m.ok()) {
      EXPECT_EQ(m->type(), CV_8UC3);
      EXPECT_LE(int64_t{m->cols} * m->rows, kMax);
    }
  });
}

TEST(ImageDecodeFuzz, RandomRawFrames) {
  const std::vector<uint32_t> dims = {0, 1, 2, 3, 7, 16, 31, 64, 1000, 1025, 65536, 0xFFFFFFFF};
  constexpr int64_t kMax = 1 << 16;
  ForEachIteration(Params(5000), [&](int, std::mt19937_64& rng) {
    v1::Image img;
    v1::RawImage* raw = img.mutable_raw();
    raw->set_width(Coin(rng) ? Pick(rng, dims) : static_cast<uint32_t>(Below(rng, 40)));
    raw->set_height(Coin(rng) ? Pick(rng, dims) : static_cast<uint32_t>(Below(rng, 40)));
    raw->set_format(static_cast<v1::PixelFormat>(
        Below(rng, 8) == 0 ? static_cast<int>(rng()) : static_cast<int>(Below(rng, 7))));
    const int ch = std::max(1, server::ChannelsOf(raw->format()));
    uint64_t want = uint64_t{raw->width()} * raw->height() * ch;
    size_t n = want <= (1u << 20) && Coin(rng, 0.7) ? want : Below(rng, 5000);
    if (Coin(rng, 0.2)) n = n == 0 ? 1 : n - 1 + Below(rng, 3);  // off by one
    raw->set_pixels(std::string(n, static_cast<char>(rng())));
    CheckDecode(img, kMax);
  });
}

TEST(ImageDecodeFuzz, EmptyAndUnsetImages) {
  for (v1::Image img : {v1::Image(), EncodedImage(""), EncodedImage("\xFF"),
                        EncodedImage(std::string("\x89PNG\r\n\x1a\n", 8))}) {
    absl::StatusOr<cv::Mat> m = DecodeImage(img, 1 << 20, "frame.image");
    EXPECT_EQ(m.status().code(), StatusCode::kInvalidArgument) << m.status();
    EXPECT_NE(m.status().message().find("frame.image"), std::string::npos) << m.status();
  }
}

}  // namespace
}  // namespace rubi::fuzz
