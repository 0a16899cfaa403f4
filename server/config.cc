#include "server/config.h"

#include <cmath>
#include <exception>
#include <fstream>
#include <regex>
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
               "models_dir", "episodes", "grpc", "faces", "store", "privacy", "auth", "tls",
               "retention", "limits"},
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
  YAML::Node faces = root["faces"];
  if (faces && faces.IsMap()) {
    UnknownKeys(faces,
                {"enabled", "faceapi_dir", "detector", "identity", "net_backend", "yunet_model",
                 "haar_cascade", "workers", "max_pixels", "max_clock_skew_seconds",
                 "stream_drop_policy", "cluster_unknown", "unknown_retention_days", "age_gender"},
                "faces.", &unknown);
  }
  YAML::Node store = root["store"];
  if (store && store.IsMap()) {
    UnknownKeys(store, {"backend", "path", "postgres", "identity_refresh_seconds"}, "store.",
                &unknown);
  }
  YAML::Node postgres = store && store.IsMap() ? store["postgres"] : YAML::Node();
  if (postgres && postgres.IsMap()) {
    UnknownKeys(postgres, {"dsn", "password_file", "pool_size"}, "store.postgres.", &unknown);
  }
  YAML::Node privacy = root["privacy"];
  if (privacy && privacy.IsMap()) {
    UnknownKeys(privacy, {"store_thumbnails"}, "privacy.", &unknown);
  }
  YAML::Node retention = root["retention"];
  if (retention && retention.IsMap()) {
    UnknownKeys(
        retention,
        {"sightings_days", "thumbnail_days", "unknown_descriptor_days", "purge_interval_seconds"},
        "retention.", &unknown);
  }
  YAML::Node auth = root["auth"];
  if (auth && auth.IsMap()) {
    UnknownKeys(auth, {"credentials_file", "allow_unauthenticated"}, "auth.", &unknown);
  }
  YAML::Node tls = root["tls"];
  if (tls && tls.IsMap()) {
    UnknownKeys(tls, {"cert_file", "key_file", "client_ca_file"}, "tls.", &unknown);
  }
  YAML::Node limits = root["limits"];
  if (limits && limits.IsMap()) {
    UnknownKeys(limits,
                {"frame_queue", "streams_per_client", "episodes_per_client",
                 "frame_stream_idle_seconds", "max_activity_age_days"},
                "limits.", &unknown);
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
  Read(root, "models_dir", &c.models_dir);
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
  if (faces) {
    Read(faces, "enabled", &c.faces_enabled);
    Read(faces, "faceapi_dir", &c.faceapi_dir);
    Read(faces, "detector", &c.face_detector);
    Read(faces, "identity", &c.face_identity);
    Read(faces, "net_backend", &c.face_net_backend);
    Read(faces, "yunet_model", &c.yunet_model);
    Read(faces, "haar_cascade", &c.haar_cascade);
    Read(faces, "workers", &c.face_workers);
    Read(faces, "max_pixels", &c.max_pixels);
    Read(faces, "max_clock_skew_seconds", &c.max_clock_skew_seconds);
    Read(faces, "stream_drop_policy", &c.stream_drop_policy);
    Read(faces, "cluster_unknown", &c.cluster_unknown);
    Read(faces, "age_gender", &c.face_age_gender);
    Read(faces, "unknown_retention_days", &c.unknown_retention_days);
  }
  if (store) {
    Read(store, "backend", &c.store_backend);
    Read(store, "path", &c.store_path);
    Read(store, "identity_refresh_seconds", &c.identity_refresh_seconds);
  }
  if (postgres) {
    Read(postgres, "dsn", &c.postgres_dsn);
    Read(postgres, "password_file", &c.postgres_password_file);
    Read(postgres, "pool_size", &c.postgres_pool_size);
  }
  if (privacy) Read(privacy, "store_thumbnails", &c.store_thumbnails);
  if (retention) {
    Read(retention, "sightings_days", &c.retention_sightings_days);
    Read(retention, "thumbnail_days", &c.retention_thumbnail_days);
    Read(retention, "purge_interval_seconds", &c.retention_purge_interval_seconds);
    if (retention["unknown_descriptor_days"]) {
      const double days = retention["unknown_descriptor_days"].as<double>();
      // faces.unknown_retention_days is the older name of the same setting.
      if (faces && faces["unknown_retention_days"] && c.unknown_retention_days != days) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "%s: retention.unknown_descriptor_days (%g) and faces.unknown_retention_days (%g) "
            "are one setting; keep only retention.unknown_descriptor_days",
            origin, days, c.unknown_retention_days));
      }
      c.unknown_retention_days = days;
    }
  }
  if (auth) {
    Read(auth, "credentials_file", &c.credentials_file);
    Read(auth, "allow_unauthenticated", &c.allow_unauthenticated);
  }
  if (limits) {
    Read(limits, "frame_queue", &c.frame_queue);
    Read(limits, "streams_per_client", &c.streams_per_client);
    Read(limits, "episodes_per_client", &c.episodes_per_client);
    Read(limits, "frame_stream_idle_seconds", &c.frame_stream_idle_seconds);
    Read(limits, "max_activity_age_days", &c.max_activity_age_days);
  }
  if (tls) {
    Read(tls, "cert_file", &c.tls_cert_file);
    Read(tls, "key_file", &c.tls_key_file);
    Read(tls, "client_ca_file", &c.tls_client_ca_file);
  }
  return c;
}

}  // namespace

bool DsnHasPassword(const std::string& dsn) {
  // keyword=value form: a "password" keyword; URI form: user:password@host.
  static const std::regex kKeyword(R"((^|\s)password\s*=)");
  static const std::regex kUri(R"(^postgres(ql)?://[^/@?]*:[^/@?]*@)");
  return std::regex_search(dsn, kKeyword) || std::regex_search(dsn, kUri);
}

std::optional<int> ParseFlags(int argc, char** argv, Flags* flags) {
  CLI::App app{"rubid: the rubi perception daemon (active object recognition over gRPC)"};
  app.add_option("--config", flags->config_path, "YAML configuration file")
      ->check(CLI::ExistingFile);
  app.add_option("--listen", flags->listen, "gRPC address host:port (port 0 picks one)");
  app.add_option("--metrics-listen", flags->metrics_listen,
                 "Prometheus /metrics address host:port; \"\" disables");
  app.add_option("--model-dir", flags->model_dirs,
                 "Object model directory (repeatable; replaces the file's `models`)");
  app.add_option("--models-dir", flags->models_dir,
                 "without --model-dir: load every object model directory under this folder "
                 "(default var/models/aor; none there: no AOR models)");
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
  app.add_option("--faces", flags->faces_enabled,
                 "Face services: auto (on when the face-api weights exist), true, false");
  app.add_option("--faceapi-dir", flags->faceapi_dir, "face-api weights directory");
  app.add_option("--face-detector", flags->face_detector, "auto|tiny|ssd|haar|yunet");
  app.add_option("--face-identity", flags->face_identity, "fused|deep|classic");
  app.add_option("--face-age-gender", flags->face_age_gender,
                 "all|unknown|off: faces that get face-api's age/gender estimate");
  app.add_option("--face-net-backend", flags->face_net_backend,
                 "xnnpack|opencv: inference library of the face-api nets");
  app.add_option("--yunet-model", flags->yunet_model,
                 "YuNet ONNX file (for --face-detector yunet)");
  app.add_option("--face-workers", flags->face_workers,
                 "Threads analysing frames (0: one per core)");
  app.add_option("--max-pixels", flags->max_pixels,
                 "Largest image accepted, width x height pixels (checked before decoding)");
  app.add_option("--max-clock-skew", flags->max_clock_skew,
                 "Largest |capture_time - now| accepted, seconds");
  app.add_option("--stream-drop-policy", flags->stream_drop_policy,
                 "StreamFrames default when a stream does not choose: drop_oldest|wait");
  app.add_option("--cluster-unknown", flags->cluster_unknown,
                 "Keep unknown faces' descriptors for People.ListUnknownClusters (default false)");
  app.add_option("--unknown-retention-days", flags->unknown_retention_days,
                 "Days an unknown face's descriptor is kept (default 14)");
  app.add_option("--retention-sightings-days", flags->retention_sightings_days,
                 "Days a sighting is kept after capture (0: forever; default 365)");
  app.add_option("--retention-thumbnail-days", flags->retention_thumbnail_days,
                 "Days a stored face thumbnail is kept (0: forever; default 30)");
  app.add_option("--retention-purge-interval", flags->retention_purge_interval_seconds,
                 "Seconds between scheduled retention purges (default 3600)");
  app.add_option("--store", flags->store_path, "SQLite store file (\":memory:\" for tests)");
  app.add_option("--store-backend", flags->store_backend, "store backend: sqlite | postgres");
  app.add_option("--postgres-dsn", flags->postgres_dsn,
                 "PostgreSQL libpq connection string (no password: see --postgres-password-file)");
  app.add_option("--postgres-password-file", flags->postgres_password_file,
                 "file whose first line is the PostgreSQL password");
  app.add_option("--postgres-pool-size", flags->postgres_pool_size,
                 "PostgreSQL connections for queries (the sighting writer has one more)");
  app.add_option("--identity-refresh", flags->identity_refresh_seconds,
                 "seconds between checks for enrolments made through other replicas");
  app.add_option("--store-thumbnails", flags->store_thumbnails,
                 "Keep a small face thumbnail with each sighting (default false)");
  app.add_option("--credentials-file", flags->credentials_file,
                 "YAML list of {name, role, token_sha256} (rubictl credential new); every call "
                 "but health then needs 'authorization: Bearer <token>'");
  app.add_option("--allow-unauthenticated", flags->allow_unauthenticated,
                 "Serve a non-loopback --listen without a credentials file (default false)");
  app.add_option("--tls-cert-file", flags->tls_cert_file,
                 "PEM certificate chain (leaf first); serves gRPC over TLS (rubictl tls "
                 "new-server makes one)");
  app.add_option("--tls-key-file", flags->tls_key_file,
                 "PEM private key of --tls-cert-file (keep it mode 0600)");
  app.add_option("--tls-client-ca-file", flags->tls_client_ca_file,
                 "PEM CA certificate(s); clients must present a certificate signed by one "
                 "(mutual TLS)");
  app.add_option("--frame-queue", flags->frame_queue,
                 "Frames waiting for analysis before new ones are refused RESOURCE_EXHAUSTED "
                 "(limits.frame_queue, default 64)");
  app.add_option("--streams-per-client", flags->streams_per_client,
                 "Concurrent streams one credential (or connection) may hold; 0: no cap "
                 "(default 100)");
  app.add_option("--episodes-per-client", flags->episodes_per_client,
                 "Open episodes one credential (or connection) may hold; 0: no cap "
                 "(default 1000)");
  app.add_option("--frame-stream-idle", flags->frame_stream_idle_seconds,
                 "Seconds a StreamFrames stream may go without a frame before it is ended; 0: "
                 "never (default 300)");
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
  if (flags.models_dir) c.models_dir = *flags.models_dir;
  if (flags.idle_timeout) c.idle_timeout_seconds = *flags.idle_timeout;
  if (flags.shutdown_grace) c.shutdown_grace_seconds = *flags.shutdown_grace;
  if (flags.max_episodes) c.max_episodes = *flags.max_episodes;
  if (flags.max_message_bytes) c.max_message_bytes = *flags.max_message_bytes;
  if (flags.faces_enabled) c.faces_enabled = *flags.faces_enabled;
  if (flags.faceapi_dir) c.faceapi_dir = *flags.faceapi_dir;
  if (flags.face_detector) c.face_detector = *flags.face_detector;
  if (flags.face_identity) c.face_identity = *flags.face_identity;
  if (flags.face_age_gender) c.face_age_gender = *flags.face_age_gender;
  if (flags.face_net_backend) c.face_net_backend = *flags.face_net_backend;
  if (flags.yunet_model) c.yunet_model = *flags.yunet_model;
  if (flags.face_workers) c.face_workers = *flags.face_workers;
  if (flags.max_pixels) c.max_pixels = *flags.max_pixels;
  if (flags.max_clock_skew) c.max_clock_skew_seconds = *flags.max_clock_skew;
  if (flags.stream_drop_policy) c.stream_drop_policy = *flags.stream_drop_policy;
  if (flags.store_path) c.store_path = *flags.store_path;
  if (flags.store_backend) c.store_backend = *flags.store_backend;
  if (flags.postgres_dsn) c.postgres_dsn = *flags.postgres_dsn;
  if (flags.postgres_password_file) c.postgres_password_file = *flags.postgres_password_file;
  if (flags.postgres_pool_size) c.postgres_pool_size = *flags.postgres_pool_size;
  if (flags.identity_refresh_seconds) c.identity_refresh_seconds = *flags.identity_refresh_seconds;
  if (flags.cluster_unknown) c.cluster_unknown = *flags.cluster_unknown;
  if (flags.unknown_retention_days) c.unknown_retention_days = *flags.unknown_retention_days;
  if (flags.store_thumbnails) c.store_thumbnails = *flags.store_thumbnails;
  if (flags.retention_sightings_days) c.retention_sightings_days = *flags.retention_sightings_days;
  if (flags.retention_thumbnail_days) c.retention_thumbnail_days = *flags.retention_thumbnail_days;
  if (flags.retention_purge_interval_seconds) {
    c.retention_purge_interval_seconds = *flags.retention_purge_interval_seconds;
  }
  if (flags.credentials_file) c.credentials_file = *flags.credentials_file;
  if (flags.allow_unauthenticated) c.allow_unauthenticated = *flags.allow_unauthenticated;
  if (flags.tls_cert_file) c.tls_cert_file = *flags.tls_cert_file;
  if (flags.tls_key_file) c.tls_key_file = *flags.tls_key_file;
  if (flags.tls_client_ca_file) c.tls_client_ca_file = *flags.tls_client_ca_file;
  if (flags.frame_queue) c.frame_queue = *flags.frame_queue;
  if (flags.streams_per_client) c.streams_per_client = *flags.streams_per_client;
  if (flags.episodes_per_client) c.episodes_per_client = *flags.episodes_per_client;
  if (flags.frame_stream_idle_seconds) {
    c.frame_stream_idle_seconds = *flags.frame_stream_idle_seconds;
  }
  if (absl::Status s = ValidateConfig(c); !s.ok()) return s;
  return c;
}

absl::Status ValidateConfig(const Config& c) {
  auto bad = [](auto&&... args) { return absl::InvalidArgumentError(absl::StrFormat(args...)); };
  if (c.listen.empty()) return bad("listen must be host:port, e.g. 127.0.0.1:50051");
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
  static const std::set<std::string> kEnabled = {"auto", "true", "false"};
  if (!kEnabled.count(c.faces_enabled)) {
    return bad("faces.enabled (--faces) \"%s\" is not one of auto, true, false", c.faces_enabled);
  }
  static const std::set<std::string> kDetectors = {"auto", "tiny", "ssd", "haar", "yunet"};
  if (!kDetectors.count(c.face_detector)) {
    return bad("faces.detector (--face-detector) \"%s\" is not one of auto, tiny, ssd, haar, yunet",
               c.face_detector);
  }
  if (c.face_detector == "yunet" && c.yunet_model.empty()) {
    return bad("faces.detector yunet needs faces.yunet_model (--yunet-model), the ONNX file");
  }
  if (c.face_identity != "fused" && c.face_identity != "deep" && c.face_identity != "classic") {
    return bad("faces.identity (--face-identity) \"%s\" is not one of fused, deep, classic",
               c.face_identity);
  }
  if (c.face_age_gender != "all" && c.face_age_gender != "unknown" && c.face_age_gender != "off") {
    return bad("faces.age_gender (--face-age-gender) \"%s\" is not one of all, unknown, off",
               c.face_age_gender);
  }
  if (c.cluster_unknown && c.face_identity == "classic") {
    return bad(
        "faces.cluster_unknown (--cluster-unknown) needs faces.identity: deep or fused (clusters "
        "compare face-api descriptors), got \"%s\"",
        c.face_identity);
  }
  if (c.face_net_backend != "xnnpack" && c.face_net_backend != "opencv") {
    return bad("faces.net_backend (--face-net-backend) \"%s\" is not one of xnnpack, opencv",
               c.face_net_backend);
  }
  if (c.face_workers < 0 || c.face_workers > 256) {
    return bad("faces.workers (--face-workers) must be in 0..256 (0: one per core), got %d",
               c.face_workers);
  }
  if (c.max_pixels < 1)
    return bad("faces.max_pixels (--max-pixels) must be >= 1, got %d", c.max_pixels);
  if (!(std::isfinite(c.unknown_retention_days) && c.unknown_retention_days > 0)) {
    return bad(
        "retention.unknown_descriptor_days (faces.unknown_retention_days, "
        "--unknown-retention-days) must be > 0, got %g",
        c.unknown_retention_days);
  }
  if (!(std::isfinite(c.retention_sightings_days) && c.retention_sightings_days >= 0)) {
    return bad(
        "retention.sightings_days (--retention-sightings-days) must be >= 0 (0 keeps sightings "
        "forever), got %g",
        c.retention_sightings_days);
  }
  if (!(std::isfinite(c.retention_thumbnail_days) && c.retention_thumbnail_days >= 0)) {
    return bad(
        "retention.thumbnail_days (--retention-thumbnail-days) must be >= 0 (0 keeps thumbnails "
        "as long as their sighting), got %g",
        c.retention_thumbnail_days);
  }
  if (!(std::isfinite(c.retention_purge_interval_seconds) &&
        c.retention_purge_interval_seconds >= 1 &&
        c.retention_purge_interval_seconds <= 7 * 86400)) {
    return bad(
        "retention.purge_interval_seconds (--retention-purge-interval) must be in [1, 604800], "
        "got %g",
        c.retention_purge_interval_seconds);
  }
  if (!(std::isfinite(c.max_clock_skew_seconds) && c.max_clock_skew_seconds > 0)) {
    return bad("faces.max_clock_skew_seconds (--max-clock-skew) must be > 0, got %g",
               c.max_clock_skew_seconds);
  }
  if (c.stream_drop_policy != "drop_oldest" && c.stream_drop_policy != "wait") {
    return bad(
        "faces.stream_drop_policy (--stream-drop-policy) \"%s\" is not one of drop_oldest, wait",
        c.stream_drop_policy);
  }
  if (c.store_backend != "sqlite" && c.store_backend != "postgres") {
    return bad("store.backend (--store-backend) \"%s\" is not one of sqlite, postgres",
               c.store_backend);
  }
  if (c.store_backend == "sqlite" && c.store_path.empty()) {
    return bad("store.path (--store) must be a file path or \":memory:\"");
  }
  if (c.store_backend == "postgres" && c.postgres_dsn.empty()) {
    return bad(
        "store.backend is postgres but store.postgres.dsn (--postgres-dsn) is empty; give a "
        "libpq connection string such as \"host=db.school.lan port=5432 dbname=rubi user=rubi\"");
  }
  if (c.store_backend == "postgres" && DsnHasPassword(c.postgres_dsn)) {
    return bad(
        "store.postgres.dsn must not contain the password (it would reach process listings and "
        "logs); put it in a file named by store.postgres.password_file");
  }
  if (c.postgres_pool_size < 1 || c.postgres_pool_size > 64) {
    return bad("store.postgres.pool_size (--postgres-pool-size) must be in 1..64, got %d",
               c.postgres_pool_size);
  }
  if (!(std::isfinite(c.identity_refresh_seconds) && c.identity_refresh_seconds > 0 &&
        c.identity_refresh_seconds <= 3600)) {
    return bad("store.identity_refresh_seconds (--identity-refresh) must be in (0, 3600], got %g",
               c.identity_refresh_seconds);
  }
  static const std::set<std::string> kLevels = {"trace", "debug",    "info", "warn",
                                                "error", "critical", "off"};
  if (!kLevels.count(c.log_level)) {
    return bad("log_level \"%s\" is not one of trace, debug, info, warn, error, critical, off",
               c.log_level);
  }
  if (!(std::isfinite(c.max_activity_age_days) && c.max_activity_age_days >= 0)) {
    return bad("limits.max_activity_age_days must be >= 0 (0: no bound), got %g",
               c.max_activity_age_days);
  }
  if (c.frame_queue < 1 || c.frame_queue > 100000) {
    return bad("limits.frame_queue (--frame-queue) must be in 1..100000, got %d", c.frame_queue);
  }
  if (c.streams_per_client < 0) {
    return bad("limits.streams_per_client (--streams-per-client) must be >= 0 (0: no cap), got %d",
               c.streams_per_client);
  }
  if (c.episodes_per_client < 0) {
    return bad(
        "limits.episodes_per_client (--episodes-per-client) must be >= 0 (0: no cap), got %d",
        c.episodes_per_client);
  }
  if (!(std::isfinite(c.frame_stream_idle_seconds) && c.frame_stream_idle_seconds >= 0)) {
    return bad(
        "limits.frame_stream_idle_seconds (--frame-stream-idle) must be >= 0 (0: never), got %g",
        c.frame_stream_idle_seconds);
  }
  if (c.tls_cert_file.empty() != c.tls_key_file.empty()) {
    return bad(
        "tls.cert_file (--tls-cert-file) and tls.key_file (--tls-key-file) go together: "
        "%s is set, %s is not",
        c.tls_cert_file.empty() ? "key_file" : "cert_file",
        c.tls_cert_file.empty() ? "cert_file" : "key_file");
  }
  if (!c.tls_client_ca_file.empty() && c.tls_cert_file.empty()) {
    return bad(
        "tls.client_ca_file (--tls-client-ca-file) needs tls.cert_file and tls.key_file: "
        "mutual TLS is TLS with client certificates");
  }
  return absl::OkStatus();
}

bool IsLoopbackListen(const std::string& listen) {
  std::string host = listen;
  const size_t colon = listen.rfind(':');
  if (colon != std::string::npos) host = listen.substr(0, colon);
  if (host == "localhost" || host == "[::1]") return true;
  // 127.0.0.0/8, written as four dotted decimal numbers.
  if (host.rfind("127.", 0) != 0) return false;
  int parts = 1;
  for (char ch : host) {
    if (ch == '.') {
      ++parts;
    } else if (ch < '0' || ch > '9') {
      return false;
    }
  }
  return parts == 4 && host.back() != '.';
}

absl::Status ValidateAuthExposure(const Config& c) {
  if (!c.credentials_file.empty() || c.allow_unauthenticated || IsLoopbackListen(c.listen)) {
    return absl::OkStatus();
  }
  return absl::FailedPreconditionError(absl::StrFormat(
      "listen %s is not a loopback address and no credentials are configured: anyone who can "
      "reach it could read and change children's face data. Set auth.credentials_file "
      "(--credentials-file; `rubictl credential new` makes entries), or set "
      "auth.allow_unauthenticated: true (--allow-unauthenticated true) if something in front of "
      "rubid authenticates callers",
      c.listen));
}

bool TokensInClear(const Config& c) {
  return !c.credentials_file.empty() && !c.tls_enabled() && !IsLoopbackListen(c.listen);
}

std::string ConfigSummary(const Config& c) {
  return absl::StrFormat(
      "listen=%s metrics_listen=%s models=[%s] idle_timeout=%gs capacity=%d "
      "default_max_steps=%d max_message_bytes=%d shutdown_grace=%gs log_level=%s faces=%s "
      "detector=%s identity=%s net_backend=%s faceapi_dir=%s face_workers=%d max_pixels=%d "
      "store=%s store_thumbnails=%s auth=%s tls=%s",
      c.listen, c.metrics_listen.empty() ? "(disabled)" : c.metrics_listen,
      absl::StrJoin(c.model_dirs, ", "), c.idle_timeout_seconds, c.max_episodes,
      c.default_max_steps, c.max_message_bytes, c.shutdown_grace_seconds, c.log_level,
      c.faces_enabled, c.face_detector, c.face_identity, c.face_net_backend, c.faceapi_dir,
      c.face_workers, c.max_pixels,
      c.store_backend == "postgres" ? "postgres (" + c.postgres_dsn + ")" : c.store_path,
      c.store_thumbnails ? "true" : "false",
      !c.credentials_file.empty() ? c.credentials_file
      : c.allow_unauthenticated   ? "(unauthenticated, allowed)"
                                  : "(none)",
      !c.tls_enabled() ? "off"
      : c.tls_client_ca_file.empty()
          ? c.tls_cert_file
          : c.tls_cert_file + " (mutual, clients of " + c.tls_client_ca_file + ")");
}

}  // namespace rubi::server
