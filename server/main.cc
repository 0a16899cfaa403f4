// rubid: the rubi perception daemon. Parses the configuration, loads the
// object models and the face pipeline, opens the store, serves
// rubi.v1.ActiveRecognition, rubi.v1.Perception and rubi.v1.People (plus
// grpc.health.v1 and reflection) and /metrics, and shuts down gracefully on SIGTERM/SIGINT.
// Exit codes: 0 clean shutdown, 1 startup error (logged), 2 usage error.
#include <pthread.h>
#include <signal.h>

#include <cstdlib>

#include "absl/strings/str_join.h"
#include "server/config.h"
#include "server/model_registry.h"
#include "server/rubid_server.h"
#include "spdlog/spdlog.h"

namespace {

int Fail(const absl::Status& status) {
  spdlog::critical("rubid failed to start: {}", std::string(status.message()));
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace rubi::server;
  // Block the shutdown signals before any thread exists so every thread
  // inherits the mask and only sigwait below receives them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  Flags flags;
  if (auto exit_code = ParseFlags(argc, argv, &flags)) return *exit_code == 0 ? 0 : 2;
  auto config = BuildConfig(flags);
  if (!config.ok()) return Fail(config.status());
  spdlog::set_level(spdlog::level::from_str(config->log_level));
  spdlog::info("rubid starting: {}", ConfigSummary(*config));

  std::vector<std::filesystem::path> dirs(config->model_dirs.begin(), config->model_dirs.end());
  if (dirs.empty()) dirs = ModelRegistry::ModelDirsUnder(config->models_dir);
  auto models = ModelRegistry::Load(dirs);
  if (!models.ok()) return Fail(models.status());
  if ((*models)->models().empty()) {
    spdlog::warn(
        "no object models (none given with --model-dir / `models`, none under {}): "
        "rubi.v1.ActiveRecognition answers FAILED_PRECONDITION until one is added",
        config->models_dir);
  }
  for (const auto& m : (*models)->models()) {
    spdlog::info("loaded object model \"{}\": {} labels, {} actions, policies [{}], provenance: {}",
                 m->name, m->num_labels(), m->actions.size(), absl::StrJoin(m->PolicyNames(), ", "),
                 m->provenance);
  }

  auto server = RubidServer::Start(*config, *std::move(models));
  if (!server.ok()) return Fail(server.status());
  if (!config->port_file.empty()) {
    if (absl::Status s = WritePortFile(config->port_file, (*server)->port()); !s.ok()) {
      return Fail(s);
    }
  }
  if (!config->metrics_port_file.empty()) {
    if (absl::Status s = WritePortFile(config->metrics_port_file, (*server)->metrics_port());
        !s.ok()) {
      return Fail(s);
    }
  }
  spdlog::info(
      "serving rubi.v1.ActiveRecognition, rubi.v1.Perception{}, rubi.v1.People, "
      "rubi.v1.Classroom, rubi.v1.Analytics on port {}; metrics {}",
      (*server)->face_engine().available() ? "" : " (unavailable)", (*server)->port(),
      (*server)->metrics_port() > 0 ? "on port " + std::to_string((*server)->metrics_port())
                                    : std::string("disabled"));

  int signal_number = 0;
  sigwait(&signals, &signal_number);
  spdlog::info("received {}; shutting down (grace {} s)", strsignal(signal_number),
               config->shutdown_grace_seconds);
  (*server)->Shutdown();
  spdlog::info("rubid stopped; {} episode(s) were still open", (*server)->store().size());
  return 0;
}
