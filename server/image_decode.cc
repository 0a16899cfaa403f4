#include "server/image_decode.h"

#include <algorithm>
#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_format.h"

namespace rubi::server {
namespace {

constexpr unsigned char kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
constexpr unsigned char kPngIend[12] = {0, 0, 0, 0, 'I', 'E', 'N', 'D', 0xAE, 0x42, 0x60, 0x82};

uint32_t Be16(const unsigned char* p) { return (uint32_t{p[0]} << 8) | p[1]; }
uint32_t Be32(const unsigned char* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3];
}

absl::Status Bad(const std::string& msg) { return absl::InvalidArgumentError(msg); }

bool IsSof(unsigned char m) {
  // SOF0..SOF15 except DHT (C4), JPG (C8) and DAC (CC).
  return m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
}

// The orientation tag (0x0112) of an APP1 payload "Exif\0\0" + TIFF
// (byte order "II" / "MM", 42, offset of IFD0; IFD0: count, 12-byte
// entries of tag, type, count, value). 1 when absent, malformed or not 1-8.
uint32_t ExifOrientation(const unsigned char* p, size_t n) {
  if (n < 6 + 8 || std::memcmp(p, "Exif\0\0", 6) != 0) return 1;
  const unsigned char* t = p + 6;
  const size_t tn = n - 6;
  bool little;
  if (t[0] == 'I' && t[1] == 'I') {
    little = true;
  } else if (t[0] == 'M' && t[1] == 'M') {
    little = false;
  } else {
    return 1;
  }
  auto u16 = [&](size_t at) -> uint32_t {
    return little ? (uint32_t{t[at + 1]} << 8) | t[at] : Be16(t + at);
  };
  auto u32 = [&](size_t at) -> uint32_t {
    return little ? (uint32_t{t[at + 3]} << 24) | (uint32_t{t[at + 2]} << 16) |
                        (uint32_t{t[at + 1]} << 8) | t[at]
                  : Be32(t + at);
  };
  if (u16(2) != 42) return 1;
  const size_t ifd = u32(4);
  if (ifd > tn || tn - ifd < 2) return 1;
  const size_t count = u16(ifd);
  for (size_t i = 0; i < count; ++i) {
    const size_t e = ifd + 2 + 12 * i;
    if (e > tn || tn - e < 12) return 1;
    if (u16(e) != 0x0112) continue;
    if (u16(e + 2) != 3 || u32(e + 4) != 1) return 1;  // SHORT, one value
    const uint32_t v = u16(e + 8);
    return v >= 1 && v <= 8 ? v : 1;
  }
  return 1;
}

absl::StatusOr<ImageHeader> ParseJpeg(const unsigned char* b, size_t n) {
  size_t pos = 2;
  uint32_t orientation = 1;
  while (true) {
    if (pos >= n) {
      return Bad(absl::StrFormat(
          "JPEG is truncated or corrupt: no frame header (SOF marker) in its %d bytes", n));
    }
    if (b[pos] != 0xFF) {
      return Bad(absl::StrFormat(
          "JPEG is corrupt: expected a marker (0xFF) at byte %d, found 0x%02X", pos, b[pos]));
    }
    while (pos < n && b[pos] == 0xFF) ++pos;  // fill bytes
    if (pos >= n) return Bad("JPEG is truncated: it ends inside a marker");
    const unsigned char marker = b[pos++];
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;  // no length
    if (marker == 0xD9 || marker == 0xDA) {
      return Bad(absl::StrFormat(
          "JPEG is corrupt: marker 0x%02X before any frame header (SOF marker)", marker));
    }
    if (pos + 2 > n) return Bad("JPEG is truncated: it ends inside a segment length");
    const uint32_t len = Be16(b + pos);
    if (len < 2)
      return Bad(absl::StrFormat("JPEG is corrupt: segment length %d at byte %d", len, pos));
    if (IsSof(marker)) {
      if (len < 8 || pos + 8 > n) return Bad("JPEG is truncated: incomplete frame header");
      ImageHeader h;
      h.format = ImageFormat::kJpeg;
      h.height = Be16(b + pos + 3);
      h.width = Be16(b + pos + 5);
      h.channels = b[pos + 7];
      h.orientation = orientation;
      return h;
    }
    if (marker == 0xE1 && orientation == 1 && pos + len <= n) {
      orientation = ExifOrientation(b + pos + 2, len - 2);
    }
    pos += len;
  }
}

absl::StatusOr<ImageHeader> ParsePng(const unsigned char* b, size_t n) {
  if (n < 8 + 8 + 13) {
    return Bad(absl::StrFormat("PNG is truncated: %d bytes cannot hold the IHDR header", n));
  }
  if (Be32(b + 8) != 13 || std::string_view(reinterpret_cast<const char*>(b + 12), 4) != "IHDR") {
    return Bad("PNG is corrupt: the first chunk is not a 13-byte IHDR");
  }
  ImageHeader h;
  h.format = ImageFormat::kPng;
  h.width = Be32(b + 16);
  h.height = Be32(b + 20);
  switch (b[25]) {  // colour type
    case 0:
    case 3:
      h.channels = 1;
      break;
    case 4:
      h.channels = 2;
      break;
    case 2:
      h.channels = 3;
      break;
    case 6:
      h.channels = 4;
      break;
    default:
      return Bad(absl::StrFormat("PNG is corrupt: colour type %d is not 0, 2, 3, 4 or 6", b[25]));
  }
  return h;
}

absl::Status CheckPixels(uint64_t width, uint64_t height, int64_t max_pixels,
                         std::string_view field) {
  if (width == 0 || height == 0) {
    return Bad(absl::StrFormat("%s has zero size (%dx%d)", field, width, height));
  }
  const uint64_t pixels = width * height;
  if (pixels > static_cast<uint64_t>(max_pixels)) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "%s is %dx%d = %d pixels, above the limit faces.max_pixels = %d; send a smaller image",
        field, width, height, pixels, max_pixels));
  }
  return absl::OkStatus();
}

absl::StatusOr<cv::Mat> DecodeEncoded(const std::string& bytes, int64_t max_pixels,
                                      std::string_view field, uint32_t* orientation) {
  auto header = ParseImageHeader(bytes);
  if (!header.ok()) {
    return Bad(absl::StrFormat("%s.encoded: %s", field, header.status().message()));
  }
  if (absl::Status s = CheckPixels(header->width, header->height, max_pixels, field); !s.ok()) {
    return s;
  }
  const auto* b = reinterpret_cast<const unsigned char*>(bytes.data());
  size_t n = bytes.size();
  if (header->format == ImageFormat::kJpeg) {
    while (n > 2 && b[n - 1] == 0x00) --n;  // some encoders pad with zeros after EOI
    if (n < 4 || b[n - 2] != 0xFF || b[n - 1] != 0xD9) {
      return Bad(absl::StrFormat(
          "%s.encoded: JPEG is truncated: it does not end with the end-of-image marker FFD9 "
          "(%d bytes received)",
          field, bytes.size()));
    }
  } else if (n < sizeof(kPngIend) ||
             std::memcmp(b + n - sizeof(kPngIend), kPngIend, sizeof(kPngIend)) != 0) {
    return Bad(absl::StrFormat(
        "%s.encoded: PNG is truncated: it does not end with the IEND chunk (%d bytes received)",
        field, bytes.size()));
  }
  cv::Mat img;
  try {
    cv::Mat buf(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
    // The stored pixels; the orientation is applied below, by us.
    img = cv::imdecode(buf, cv::IMREAD_COLOR | cv::IMREAD_IGNORE_ORIENTATION);
  } catch (const cv::Exception& e) {
    return Bad(absl::StrFormat("%s.encoded: cannot decode the %s image: %s", field,
                               header->format == ImageFormat::kJpeg ? "JPEG" : "PNG", e.what()));
  }
  if (img.empty()) {
    return Bad(absl::StrFormat("%s.encoded: the %s data is corrupt (the decoder rejected it)",
                               field, header->format == ImageFormat::kJpeg ? "JPEG" : "PNG"));
  }
  if (static_cast<uint32_t>(img.cols) != header->width ||
      static_cast<uint32_t>(img.rows) != header->height) {
    return Bad(absl::StrFormat("%s.encoded: decoded %dx%d but the header says %dx%d", field,
                               img.cols, img.rows, header->width, header->height));
  }
  if (orientation != nullptr) *orientation = header->orientation;
  return ApplyExifOrientation(img, header->orientation);
}

absl::StatusOr<cv::Mat> DecodeRaw(const v1::RawImage& raw, int64_t max_pixels,
                                  std::string_view field) {
  const int channels = ChannelsOf(raw.format());
  if (channels == 0) {
    return Bad(absl::StrFormat(
        "%s.raw.format %d is not one of PIXEL_FORMAT_GRAY8, RGB8, BGR8, RGBA8, BGRA8", field,
        static_cast<int>(raw.format())));
  }
  if (absl::Status s = CheckPixels(raw.width(), raw.height(), max_pixels, field); !s.ok()) {
    return s;
  }
  const uint64_t expected = uint64_t{raw.width()} * raw.height() * channels;
  if (raw.pixels().size() != expected) {
    const uint64_t px = uint64_t{raw.width()} * raw.height();
    std::string hint;
    if (raw.pixels().size() % px == 0) {
      hint =
          absl::StrFormat(" (that is %d channels per pixel, the format %s has %d)",
                          raw.pixels().size() / px, v1::PixelFormat_Name(raw.format()), channels);
    }
    return Bad(absl::StrFormat(
        "%s.raw.pixels has %d bytes but width %d x height %d x %d channels (%s) = %d%s", field,
        raw.pixels().size(), raw.width(), raw.height(), channels,
        v1::PixelFormat_Name(raw.format()), expected, hint));
  }
  cv::Mat src(static_cast<int>(raw.height()), static_cast<int>(raw.width()), CV_8UC(channels),
              const_cast<char*>(raw.pixels().data()));
  cv::Mat bgr;
  switch (raw.format()) {
    case v1::PIXEL_FORMAT_GRAY8:
      cv::cvtColor(src, bgr, cv::COLOR_GRAY2BGR);
      break;
    case v1::PIXEL_FORMAT_RGB8:
      cv::cvtColor(src, bgr, cv::COLOR_RGB2BGR);
      break;
    case v1::PIXEL_FORMAT_RGBA8:
      cv::cvtColor(src, bgr, cv::COLOR_RGBA2BGR);
      break;
    case v1::PIXEL_FORMAT_BGRA8:
      cv::cvtColor(src, bgr, cv::COLOR_BGRA2BGR);
      break;
    default:
      bgr = src.clone();  // the request's buffer does not outlive the call
      break;
  }
  return bgr;
}

}  // namespace

cv::Mat ApplyExifOrientation(const cv::Mat& stored, uint32_t orientation) {
  cv::Mat out;
  switch (orientation) {
    case 2:  // mirrored left-right
      cv::flip(stored, out, 1);
      return out;
    case 3:  // upside down
      cv::rotate(stored, out, cv::ROTATE_180);
      return out;
    case 4:  // mirrored top-bottom
      cv::flip(stored, out, 0);
      return out;
    case 5:  // transposed: the stored row y is the shown column y
      cv::transpose(stored, out);
      return out;
    case 6:  // shown turned 90 degrees clockwise (a phone held upright)
      cv::rotate(stored, out, cv::ROTATE_90_CLOCKWISE);
      return out;
    case 7:  // transversed (transpose across the other diagonal)
      cv::transpose(stored, out);
      cv::flip(out, out, -1);
      return out;
    case 8:
      cv::rotate(stored, out, cv::ROTATE_90_COUNTERCLOCKWISE);
      return out;
    default:
      return stored;
  }
}

int ChannelsOf(v1::PixelFormat format) {
  switch (format) {
    case v1::PIXEL_FORMAT_GRAY8:
      return 1;
    case v1::PIXEL_FORMAT_RGB8:
    case v1::PIXEL_FORMAT_BGR8:
      return 3;
    case v1::PIXEL_FORMAT_RGBA8:
    case v1::PIXEL_FORMAT_BGRA8:
      return 4;
    default:
      return 0;
  }
}

absl::StatusOr<ImageHeader> ParseImageHeader(std::string_view bytes) {
  const auto* b = reinterpret_cast<const unsigned char*>(bytes.data());
  const size_t n = bytes.size();
  if (n == 0) return Bad("image is empty (0 bytes)");
  absl::StatusOr<ImageHeader> h;
  if (n >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) {
    h = ParseJpeg(b, n);
  } else if (n >= 8 && std::memcmp(b, kPngSignature, 8) == 0) {
    h = ParsePng(b, n);
  } else {
    std::string first;
    for (size_t i = 0; i < std::min<size_t>(n, 4); ++i) absl::StrAppendFormat(&first, "%02X", b[i]);
    return Bad(absl::StrFormat(
        "image is neither JPEG (FFD8FF) nor PNG (89504E47...): first bytes %s; send raw pixels "
        "for other formats",
        first));
  }
  if (!h.ok()) return h;
  if (h->width == 0 || h->height == 0) {
    return Bad(absl::StrFormat("image header has zero size (%dx%d)", h->width, h->height));
  }
  return h;
}

absl::StatusOr<cv::Mat> DecodeImage(const v1::Image& image, int64_t max_pixels,
                                    std::string_view field, uint32_t* orientation) {
  if (orientation != nullptr) *orientation = 1;
  switch (image.data_case()) {
    case v1::Image::kEncoded:
      if (image.encoded().empty()) {
        return Bad(absl::StrFormat("%s.encoded is empty (0 bytes)", field));
      }
      return DecodeEncoded(image.encoded(), max_pixels, field, orientation);
    case v1::Image::kRaw:
      return DecodeRaw(image.raw(), max_pixels, field);
    case v1::Image::DATA_NOT_SET:
      break;
  }
  return Bad(absl::StrFormat("%s is empty: set encoded (JPEG/PNG bytes) or raw pixels", field));
}

}  // namespace rubi::server
