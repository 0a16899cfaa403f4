// rubid's configuration: a YAML file (--config) with command-line flags
// overriding it. Every key, its default and its flag is documented in
// docs/configuration.md. Unknown YAML keys are an error (a typo must not
// silently fall back to a default).
#ifndef RUBI_SERVER_CONFIG_H_
#define RUBI_SERVER_CONFIG_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace rubi::server {

struct Config {
  std::string listen = "127.0.0.1:50051";
  std::string metrics_listen = "127.0.0.1:9464";  // "" disables
  std::string port_file;                          // gRPC port written here once serving
  std::string metrics_port_file;                  // metrics port written here once serving
  std::string log_level = "info";
  std::vector<std::string> model_dirs;
  // When model_dirs is empty: every subfolder of this one holding a
  // manifest.json is loaded (none there: rubid serves without AOR models).
  std::string models_dir = "var/models/aor";
  // episodes
  double idle_timeout_seconds = 60.0;
  int64_t max_episodes = 10000;
  int default_max_steps = 6;
  int64_t tombstones = 100000;
  // grpc: 8 MiB fits a 1920x1080 BGR raw frame (6.2 MB) and a 640x480 one many times over.
  int64_t max_message_bytes = 8 * 1024 * 1024;
  double shutdown_grace_seconds = 5.0;
  // faces (Perception and People services)
  std::string faces_enabled = "auto";  // auto | true | false
  std::string faceapi_dir = "var/models/face-api";
  std::string face_detector = "auto";        // auto | tiny | ssd | haar | yunet
  std::string face_identity = "deep";        // deep | fused | classic (docs/faces.md)
  std::string face_net_backend = "xnnpack";  // xnnpack | opencv (models/faces/net_backend.h)
  // face-api's age/gender net: all | unknown (faces left unknown) | off.
  std::string face_age_gender = "all";
  std::string yunet_model;
  std::string haar_cascade;  // empty: opencv-data's frontalface_alt2
  int face_workers = 0;      // 0: one per core
  int64_t max_pixels = 4096 * 4096;
  double max_clock_skew_seconds = 300.0;
  std::string stream_drop_policy = "drop_oldest";  // drop_oldest | wait
  // Keep unknown faces' descriptors for People.ListUnknownClusters (off: they
  // are biometric templates of people nobody enrolled; docs/faces.md).
  bool cluster_unknown = false;
  double unknown_retention_days = 14.0;
  // store (server/store/store.h): the embedded SQLite file, or a PostgreSQL
  // database shared by replicas.
  std::string store_backend = "sqlite";  // sqlite | postgres
  std::string store_path = "var/rubi.db";
  std::string postgres_dsn;            // libpq connection string, without the password
  std::string postgres_password_file;  // first line = the password
  int postgres_pool_size = 4;
  // How often a replica checks the store for enrolments made elsewhere.
  double identity_refresh_seconds = 1.0;
  // privacy
  bool store_thumbnails = false;
  // retention (docs/data-lifecycle.md): days after capture; 0 keeps forever.
  // The scheduled purge runs every retention_purge_interval_seconds (first
  // one interval after startup); Admin.PurgeExpired runs it on demand.
  // retention.unknown_descriptor_days is unknown_retention_days above.
  double retention_sightings_days = 365.0;
  double retention_thumbnail_days = 30.0;
  double retention_purge_interval_seconds = 3600.0;
  // auth (server/auth.h): no file means no checks, allowed only on loopback
  // unless allow_unauthenticated (ValidateAuthExposure).
  std::string credentials_file;
  bool allow_unauthenticated = false;
  // tls (server/tls_files.h): no cert_file means plaintext gRPC. cert_file and
  // key_file come together; client_ca_file turns on mutual TLS.
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_client_ca_file;
  bool tls_enabled() const { return !tls_cert_file.empty(); }
  // limits (server/limits.h): how far in the past an activity may start or
  // end; 0 = no bound (recorded sessions are imported with their own times).
  double max_activity_age_days = 0.0;
  // limits: scheduling and per-client caps (docs/configuration.md "Limits").
  // Frames waiting for a worker, per replica; past it RESOURCE_EXHAUSTED.
  int64_t frame_queue = 64;
  // Concurrent streams (StreamFrames + StreamEpisode) and open episodes per
  // client (credential, or connection without credentials); 0: no cap.
  int64_t streams_per_client = 100;
  int64_t episodes_per_client = 1000;
  // A StreamFrames stream with no frame for this long is ended; 0: never.
  // (StreamEpisode streams use episodes.idle_timeout_seconds.)
  double frame_stream_idle_seconds = 300.0;
};

// Flags as given on the command line; unset ones leave the file's value.
struct Flags {
  std::string config_path;
  std::optional<std::string> listen, metrics_listen, port_file, metrics_port_file, log_level;
  std::vector<std::string> model_dirs;  // non-empty replaces the file's list
  std::optional<std::string> models_dir;
  std::optional<double> idle_timeout, shutdown_grace;
  std::optional<int64_t> max_episodes, max_message_bytes;
  std::optional<std::string> face_age_gender;
  std::optional<std::string> faces_enabled, faceapi_dir, face_detector, face_identity,
      face_net_backend, yunet_model, stream_drop_policy, store_path, store_backend, postgres_dsn,
      postgres_password_file;
  std::optional<int> postgres_pool_size;
  std::optional<double> identity_refresh_seconds;
  std::optional<int> face_workers;
  std::optional<int64_t> max_pixels;
  std::optional<double> max_clock_skew;
  std::optional<bool> store_thumbnails, cluster_unknown;
  std::optional<double> unknown_retention_days;
  std::optional<double> retention_sightings_days, retention_thumbnail_days,
      retention_purge_interval_seconds;
  std::optional<std::string> credentials_file;
  std::optional<bool> allow_unauthenticated;
  std::optional<std::string> tls_cert_file, tls_key_file, tls_client_ca_file;
  std::optional<int64_t> frame_queue, streams_per_client, episodes_per_client;
  std::optional<double> frame_stream_idle_seconds;
};

// Parses argv. Returns nullopt to go on; otherwise the process exit code
// (0 after --help, non-zero after a usage error, already printed).
std::optional<int> ParseFlags(int argc, char** argv, Flags* flags);

// Reads the YAML file (if any) and applies the flags, then validates.
absl::StatusOr<Config> BuildConfig(const Flags& flags);
absl::StatusOr<Config> ParseConfigYaml(const std::string& yaml_text, const std::string& origin);
absl::Status ValidateConfig(const Config& config);

// True when the host of `listen` (host:port) is 127.0.0.0/8, [::1] or localhost.
bool IsLoopbackListen(const std::string& listen);
// A daemon without auth.credentials_file answers anyone who can reach it, so
// that is allowed only on a loopback address or with allow_unauthenticated;
// otherwise FAILED_PRECONDITION saying what to configure. RubidServer::Start
// runs it (kept out of ValidateConfig, which judges values one by one).
absl::Status ValidateAuthExposure(const Config& config);
// True when tokens would cross a network in clear: credentials are checked,
// `listen` is not loopback and TLS is off. RubidServer::Start logs a warning.
bool TokensInClear(const Config& config);

// True when a libpq connection string carries a password (a `password=`
// keyword, or user:password@ in a URI); rubid refuses such a dsn.
bool DsnHasPassword(const std::string& dsn);

// One line for the startup log.
std::string ConfigSummary(const Config& config);

}  // namespace rubi::server

#endif  // RUBI_SERVER_CONFIG_H_
