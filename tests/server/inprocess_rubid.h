// An in-process rubid for the server tests that exercise its configuration
// (credentials, TLS): the smallest Config that serves the test object model on
// 127.0.0.1:0 with no metrics endpoint, no log output, no face models and an
// in-memory store, and a Start that serves that model with it.
#ifndef RUBI_TESTS_SERVER_INPROCESS_RUBID_H_
#define RUBI_TESTS_SERVER_INPROCESS_RUBID_H_

#include <memory>

#include "absl/status/statusor.h"
#include "server/config.h"
#include "server/model_registry.h"
#include "server/rubid_server.h"
#include "tests/unit/test_models.h"

namespace rubi::testing {

inline server::Config InProcessConfig() {
  server::Config c;
  c.listen = "127.0.0.1:0";
  c.metrics_listen = "";
  c.log_level = "off";
  c.faces_enabled = "false";
  c.store_path = ":memory:";
  c.shutdown_grace_seconds = 0.5;
  return c;
}

inline absl::StatusOr<std::unique_ptr<server::RubidServer>> StartInProcess(
    const server::Config& c) {
  auto models = server::ModelRegistry::FromModels({aor::testing::MakeSharedTestModel()});
  if (!models.ok()) return models.status();
  return server::RubidServer::Start(c, *std::move(models));
}

}  // namespace rubi::testing

#endif  // RUBI_TESTS_SERVER_INPROCESS_RUBID_H_
