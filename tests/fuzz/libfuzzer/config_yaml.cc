// libFuzzer entry point for rubid's YAML readers (RUBI_LIBFUZZER=ON, clang
// only; docs/testing.md): the configuration parser and validator and the
// credentials parser. Aborts on any status other than OK / INVALID_ARGUMENT.
#include <cstdint>
#include <cstdlib>
#include <string>

#include "server/auth.h"
#include "server/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  auto config = rubi::server::ParseConfigYaml(text, "fuzz.yaml");
  if (!config.ok() && config.status().code() != absl::StatusCode::kInvalidArgument) std::abort();
  if (config.ok()) {
    absl::Status v = rubi::server::ValidateConfig(*config);
    if (!v.ok() && v.code() != absl::StatusCode::kInvalidArgument) std::abort();
  }
  auto creds = rubi::server::ParseCredentials(text, "fuzz.yaml");
  if (!creds.ok() && creds.status().code() != absl::StatusCode::kInvalidArgument) std::abort();
  return 0;
}
