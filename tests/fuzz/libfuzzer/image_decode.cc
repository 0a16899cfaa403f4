// libFuzzer entry point for server/image_decode.h (RUBI_LIBFUZZER=ON, clang
// only; docs/testing.md). The first byte picks the pixel limit, the rest is
// the encoded image. Aborts on any status outside the header's contract.
#include "server/image_decode.h"

#include <cstdint>
#include <cstdlib>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const int64_t max_pixels = int64_t{1} << (10 + data[0] % 15);
  rubi::v1::Image image;
  image.set_encoded(std::string(reinterpret_cast<const char*>(data + 1), size - 1));
  absl::StatusOr<cv::Mat> m = rubi::server::DecodeImage(image, max_pixels, "frame.image");
  if (!m.ok() && m.status().code() != absl::StatusCode::kInvalidArgument &&
      m.status().code() != absl::StatusCode::kResourceExhausted) {
    std::abort();
  }
  if (m.ok() && (m->type() != CV_8UC3 || int64_t{m->cols} * m->rows > max_pixels)) std::abort();
  return 0;
}
