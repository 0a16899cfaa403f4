// Image decoding for frames and enrolment images, hardened against hostile
// input. Contract:
//   - The dimensions of JPEG (SOFn marker) and PNG (IHDR chunk) files are read
//     from the header by our own parser, and an image above `max_pixels` is
//     refused with RESOURCE_EXHAUSTED before any pixel buffer is allocated
//     (a decompression bomb costs nothing).
//   - Truncation is detected structurally (JPEG must end with the EOI marker
//     FFD9, PNG with the IEND chunk), because cv::imdecode happily returns a
//     partially grey image for a cut-off JPEG.
//   - Raw frames must satisfy width * height * channels(format) == bytes.
//   - EXIF orientation (JPEG APP1 "Exif" segment, TIFF tag 0x0112) is read
//     by the same parser and applied on purpose: OpenCV decodes the stored
//     pixels as they are (IMREAD_IGNORE_ORIENTATION, so its own handling,
//     which differs between versions, plays no part), the size is checked
//     against the header, and then the image is flipped / rotated as the
//     tag says (values 2-8; 5-8 swap width and height). The orientation
//     applied is reported (`*orientation`): 1 when the image has no tag, a
//     value outside 1-8, or is PNG or raw. The pixel limit is the same
//     either way.
//   - Every refusal is INVALID_ARGUMENT (or RESOURCE_EXHAUSTED for the pixel
//     limit) with a message naming the field, the value and the limit.
// The result is always 8-bit BGR (3 channels). Thread-safe (no state).
#ifndef RUBI_SERVER_IMAGE_DECODE_H_
#define RUBI_SERVER_IMAGE_DECODE_H_

#include <cstdint>
#include <opencv2/core.hpp>
#include <string_view>

#include "absl/status/statusor.h"
#include "rubi/v1/perception.pb.h"

namespace rubi::server {

enum class ImageFormat { kJpeg, kPng };

struct ImageHeader {
  ImageFormat format = ImageFormat::kJpeg;
  uint32_t width = 0;
  uint32_t height = 0;
  int channels = 0;  // components (JPEG) or derived from the PNG colour type
  // EXIF orientation (1-8) from a JPEG's APP1 segment; 1 when absent or invalid.
  uint32_t orientation = 1;
};

// Parses only the header. INVALID_ARGUMENT for an empty buffer, an unknown
// signature, a malformed or truncated header, or zero dimensions.
absl::StatusOr<ImageHeader> ParseImageHeader(std::string_view bytes);

// `field` names the proto field in messages, e.g. "frame.image" or
// "images[2].image". `orientation`, when given, receives the EXIF
// orientation applied (1 = as stored).
absl::StatusOr<cv::Mat> DecodeImage(const v1::Image& image, int64_t max_pixels,
                                    std::string_view field, uint32_t* orientation = nullptr);

// Applies EXIF orientation `orientation` (1-8) to `stored`: the image as it
// is meant to be seen. Values outside 2-8 return `stored` unchanged.
cv::Mat ApplyExifOrientation(const cv::Mat& stored, uint32_t orientation);

// Bytes per pixel of a raw format; 0 for UNSPECIFIED / unknown values.
int ChannelsOf(v1::PixelFormat format);

}  // namespace rubi::server

#endif  // RUBI_SERVER_IMAGE_DECODE_H_
