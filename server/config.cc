#include "server/config.h"

#include <cmath>
#include <exception>
#include <fstream>
#include <set>
#include <sstream>

#include "CLI/CLI.hpp"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "models/aor/episode.h"
#include "yaml-cpp/yaml.h"

namespace rubi::server {
namespace {

// Collects keys of `node` that are not in `known`, as "prefix.key".
void UnknownKeys(const YAML::Node& node, const std::set<std::string>& known,
                 const std::string& prefix, std::vector<std::string>* unknown) {
  for (const auto& kv : node) {
    std::string key = kv.first.as<std::string>();
    if (!known.count(key)) unknown->push_back(prefix + key);
  }
}

template <typename T>
void Read(const YAML::Node& node, const char* key, T* out) {
  if (node[key]) *out = node[key].as<T>();
}

absl::StatusOr<Config> ParseYamlNode(const YAML::Node& root, const std::string& origin) {
  Config c;
  if (!root || root.IsNull()) return c;
  if (!root.IsMap()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: the top level must be a mapping of keys to values", origin));
  }
  std::vector<std::string> unknown;
  UnknownKeys(root,
              {"listen", "metrics_listen", "port_file", "metrics_port_file", "log_level", "models",
               "episodes", "grpc"},
              "", &unknown);
  YAML::Node episodes = root["episodes"];
  if (episodes && episodes.IsMap()) {
    UnknownKeys(episodes, {"idle_timeout_seconds", "capacity", "default_max_steps", "tombstones"},
                "episodes.", &unknown);
  }
  YAML::Node grpc = root["grpc"];
  if (grpc && grpc.IsMap()) {
    UnknownKeys(grpc, {"max_message_bytes", "shutdown_grace_seconds"}, "grpc.", &unknown);
  }
  if (!unknown.empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: unknown configuration key(s): %s (docs/configuration.md lists the "
                        "valid ones)",
                        origin, absl::StrJoin(unknown, ", ")));
  }
  Read(root, "listen", &c.listen);
  Read(root, "metrics_listen", &c.metrics_listen);
  Read(root, "port_file", &c.port_file);
  Read(root, "metrics_port_file", &c.metrics_port_file);
  Read(root, "log_level", &c.log_level);
  if (root["models"]) c.model_dirs = root["models"].as<std::vector<std::string>>();
  if (episodes) {
    Read(episodes, "idle_timeout_seconds", &c.idle_timeout_seconds);
    Read(episodes, "capacity", &c.max_episodes);
    Read(episodes, "default_max_steps", &c.default_max_steps);
    Read(episodes, "tombstones", &c.tombstones);
  }
  if (grpc) {
    Read(grpc, "max_message_bytes", &c.max_message_bytes);
    Read(grpc, "shutdown_grace_seconds", &c.shutdown_grace_seconds);
  }
  return c;
}

}  // namespace

std::optional<int> ParseFlags(int argc, char** argv, Flags* flags) {
  CLI::App app{"rubid: the rubi perception daemon (active object recognition over gRPC)"};
  app.add_option("--config", flags->config_path, "YAML configuration file")
      ->check(CLI::ExistingFile);
  app.add_option("--listen", flags->listen, "gRPC address host:port (port 0 picks one)");
  app.add_option("--metrics-listen", flags->metrics_listen,
                 "Prometheus /metrics address host:port; \"\" disables");
  app.add_option("--model-dir", flags->model_dirs,
                 "Object model directory (repeatable; replaces the file's `models`)");
  app.add_option("--port-file", flags->port_file,
                 "Write the bound gRPC port to this file once serving");
  app.add_option("--metrics-port-file", flags->metrics_port_file,
                 "Write the bound metrics port to this file once serving");
  app.add_option("--log-level", flags->log_level, "trace|debug|info|warn|error|critical|off");
  app.add_option("--idle-timeout", flags->idle_timeout,
                 "Seconds without a request after which an episode is dropped");
  app.add_option("--max-episodes", flags->max_episodes, "Maximum number of open episodes");
  app.add_option("--shutdown-grace", flags->shutdown_grace,
                 "Seconds in-flight RPCs get to finish on SIGTERM/SIGINT");
  app.add_option("--max-message-bytes", flags->max_message_bytes,
                 "Largest gRPC message accepted or sent, bytes");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return std::nullopt;
}

absl::StatusOr<Config> ParseConfigYaml(const std::string& yaml_text, const std::string& origin) {
  try {
    return ParseYamlNode(YAML::Load(yaml_text), origin);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: %s", origin, e.what()));
  }
}

absl::StatusOr<Config> BuildConfig(const Flags& flags) {
  Config c;
  if (!flags.config_path.empty()) {
    std::ifstream in(flags.config_path);
    if (!in) {
      return absl::NotFoundError(
          absl::StrFormat("cannot read configuration file %s", flags.config_path));
    }
    std::stringstream text;
    text << in.rdbuf();
    auto parsed = ParseConfigYaml(text.str(), flags.config_path);
    if (!parsed.ok()) return parsed.status();
    c = *std::move(parsed);
  }
  if (flags.listen) c.listen = *flags.listen;
  if (flags.metrics_listen) c.metrics_listen = *flags.metrics_listen;
  if (flags.port_file) c.port_file = *flags.port_file;
  if (flags.metrics_port_file) c.metrics_port_file = *flags.metrics_port_file;
  if (flags.log_level) c.log_level = *flags.log_level;
  if (!flags.model_dirs.empty()) c.model_dirs = flags.model_dirs;
  if (flags.idle_timeout) c.idle_timeout_seconds = *flags.idle_timeout;
  if (flags.shutdown_grace) c.shutdown_grace_seconds = *flags.shutdown_grace;
  if (flags.max_episodes) c.max_episodes = *flags.max_episodes;
  if (flags.max_message_bytes) c.max_message_bytes = *flags.max_message_bytes;
  if (absl::Status s = ValidateConfig(c); !s.ok()) return s;
  return c;
}

absl::Status ValidateConfig(const Config& c) {
  auto bad = [](auto&&... args) { return absl::InvalidArgumentError(absl::StrFormat(args...)); };
  if (c.listen.empty()) return bad("listen must be host:port, e.g. 127.0.0.1:50051");
  if (c.model_dirs.empty()) {
    return bad("no object models configured: set `models` in the config file or pass --model-dir");
  }
  if (!(std::isfinite(c.idle_timeout_seconds) && c.idle_timeout_seconds > 0)) {
    return bad("episodes.idle_timeout_seconds (--idle-timeout) must be > 0, got %g",
               c.idle_timeout_seconds);
  }
  if (c.max_episodes < 1) {
    return bad("episodes.capacity (--max-episodes) must be >= 1, got %d", c.max_episodes);
  }
  if (c.default_max_steps < 1 || c.default_max_steps > aor::kMaxStepsLimit) {
    return bad("episodes.default_max_steps must be in 1..%d, got %d", aor::kMaxStepsLimit,
               c.default_max_steps);
  }
  if (c.tombstones < 0) return bad("episodes.tombstones must be >= 0, got %d", c.tombstones);
  if (c.max_message_bytes < 1024 || c.max_message_bytes > (int64_t{1} << 30)) {
    return bad("grpc.max_message_bytes (--max-message-bytes) must be in 1024..1073741824, got %d",
               c.max_message_bytes);
  }
  if (!(std::isfinite(c.shutdown_grace_seconds) && c.shutdown_grace_seconds >= 0)) {
    return bad("grpc.shutdown_grace_seconds (--shutdown-grace) must be >= 0, got %g",
               c.shutdown_grace_seconds);
  }
  static const std::set<std::string> kLevels = {"trace", "debug",    "info", "warn",
                                                "error", "critical", "off"};
  if (!kLevels.count(c.log_level)) {
    return bad("log_level \"%s\" is not one of trace, debug, info, warn, error, critical, off",
               c.log_level);
  }
  return absl::OkStatus();
}

std::string ConfigSummary(const Config& c) {
  return absl::StrFormat(
      "listen=%s metrics_listen=%s models=[%s] idle_timeout=%gs capacity=%d "
      "default_max_steps=%d max_message_bytes=%d shutdown_grace=%gs log_level=%s",
      c.listen, c.metrics_listen.empty() ? "(disabled)" : c.metrics_listen,
      absl::StrJoin(c.model_dirs, ", "), c.idle_timeout_seconds, c.max_episodes,
      c.default_max_steps, c.max_message_bytes, c.shutdown_grace_seconds, c.log_level);
}

}  // namespace rubi::server
