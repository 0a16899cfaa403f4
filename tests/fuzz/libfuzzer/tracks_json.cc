// libFuzzer entry point for models/aor_learn/dataset.h ReadTrackDataset
// (RUBI_LIBFUZZER=ON, clang only; docs/testing.md): each input is written as
// tracks.json into a scratch directory and read without the image checks.
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "models/aor_learn/dataset.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                           ("rubi_libfuzzer_tracks_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  {
    std::ofstream out(dir / "tracks.json", std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  auto ds = rubi::aor::learn::ReadTrackDataset(dir, /*check_images=*/false);
  const absl::StatusCode c = ds.status().code();
  if (!ds.ok() && c != absl::StatusCode::kInvalidArgument && c != absl::StatusCode::kDataLoss &&
      c != absl::StatusCode::kNotFound) {
    std::abort();
  }
  return 0;
}
