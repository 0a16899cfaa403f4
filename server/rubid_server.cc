#include "server/rubid_server.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "grpcpp/security/server_credentials.h"
#include "server/tls_files.h"
#include "spdlog/spdlog.h"

namespace rubi::server {
namespace {

constexpr char kServiceName[] = "rubi.v1.ActiveRecognition";
constexpr char kDefaultHaarCascade[] =
    "/usr/share/opencv4/haarcascades/haarcascade_frontalface_alt2.xml";
// A file every complete face-api weights directory has.
constexpr char kFaceApiProbe[] = "face_landmark_68_model-weights_manifest.json";

// Plaintext without tls.cert_file; otherwise the checked files, with client
// certificates required and verified when tls.client_ca_file is set.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const Config& config) {
  if (!config.tls_enabled()) {
    if (TokensInClear(config)) {
      spdlog::warn(
          "listen {} is not a loopback address and TLS is off: bearer tokens and face data cross "
          "the network in clear; set tls.cert_file and tls.key_file (docs/configuration.md, "
          "\"TLS\")",
          config.listen);
    }
    return grpc::InsecureServerCredentials();
  }
  auto files = LoadServerTls(config.tls_cert_file, config.tls_key_file, config.tls_client_ca_file);
  if (!files.ok()) return files.status();
  for (const std::string& w : files->warnings) spdlog::warn("tls: {}", w);
  spdlog::info("tls: {}", files->summary);
  const bool mutual = !files->client_ca_pem.empty();
  grpc::SslServerCredentialsOptions options(
      mutual ? GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY
             : GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  options.pem_root_certs = files->client_ca_pem;
  options.pem_key_cert_pairs.push_back({files->private_key_pem, files->cert_chain_pem});
  return grpc::SslServerCredentials(options);
}

// The store's directory holds the -wal and -journal files, which keep
// deleted pages until a checkpoint: rubid creates it 0700 (SqliteStore) and
// warns when an existing one lets others in.
void WarnIfStoreDirectoryShared(const Config& config) {
  if (config.store_backend != "sqlite" || config.store_path == ":memory:") return;
  std::filesystem::path dir = std::filesystem::path(config.store_path).parent_path();
  if (dir.empty()) dir = ".";
  std::error_code ec;
  const auto perms = std::filesystem::status(dir, ec).permissions();
  if (ec) return;
  if ((perms & (std::filesystem::perms::group_all | std::filesystem::perms::others_all)) !=
      std::filesystem::perms::none) {
    spdlog::warn(
        "the store's directory {} is open to its group or others (mode {:o}): they can read or "
        "replace the store's -wal and -journal files; chmod 700 it (docs/data-lifecycle.md)",
        absl::CHexEscape(dir.string()), static_cast<unsigned>(perms) & 0777u);
  }
}

}  // namespace

absl::StatusOr<std::unique_ptr<faces::FacePipeline>> MakeFacePipeline(const Config& config,
                                                                      std::string* unavailable) {
  if (config.faces_enabled == "false") {
    *unavailable =
        "the face services are disabled on this daemon (faces.enabled: false / --faces false)";
    return nullptr;
  }
  faces::PipelineConfig pc;
  pc.detector.faceapi_dir = config.faceapi_dir;
  pc.detector.haar_cascade =
      config.haar_cascade.empty() ? std::string(kDefaultHaarCascade) : config.haar_cascade;
  pc.detector.yunet_model = config.yunet_model;
  auto backend = faces::ParseNetBackend(config.face_net_backend);
  if (!backend.ok()) return backend.status();
  pc.detector.net_backend = *backend;
  std::error_code ec;
  if (!std::filesystem::exists(std::filesystem::path(config.faceapi_dir) / kFaceApiProbe, ec)) {
    std::string msg = absl::StrFormat(
        "face models not installed: %s has no face-api weights; run "
        "scripts/fetch-face-models.sh (or point faces.faceapi_dir / --faceapi-dir at them)",
        config.faceapi_dir);
    if (config.faces_enabled == "true") return absl::FailedPreconditionError(msg);
    *unavailable = msg;
    return nullptr;
  }
  if (config.face_detector == "auto") {
    pc.detector.kind = faces::BestAvailableDetector(pc.detector);
  } else {
    auto kind = faces::ParseDetectorName(config.face_detector);
    if (!kind.ok()) return kind.status();
    pc.detector.kind = *kind;
  }
  auto identity = faces::ParseIdentityPipeline(config.face_identity);
  if (!identity.ok()) return identity.status();
  pc.identity = *identity;
  auto age_gender = faces::ParseAgeGenderMode(config.face_age_gender);
  if (!age_gender.ok()) return age_gender.status();
  pc.age_gender = *age_gender;
  pc.workers = config.face_workers > 0
                   ? config.face_workers
                   : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  auto pipeline = faces::FacePipeline::Create(pc);
  if (!pipeline.ok()) {
    return absl::Status(
        pipeline.status().code(),
        absl::StrFormat("cannot load the face pipeline (detector %s, identity %s): "
                        "%s",
                        faces::DetectorName(pc.detector.kind),
                        faces::IdentityPipelineName(pc.identity), pipeline.status().message()));
  }
  return pipeline;
}

absl::Status RubidServer::StartFaces() {
  StoreOptions so;
  so.backend = config_.store_backend;
  so.sqlite_path = config_.store_path;
  so.postgres_dsn = config_.postgres_dsn;
  so.postgres_password_file = config_.postgres_password_file;
  so.postgres_pool_size = config_.postgres_pool_size;
  so.writer.on_commit = [this, backend = so.backend](absl::Duration elapsed, size_t rows, bool ok) {
    metrics_.StoreCommitted(backend, elapsed, rows, ok);
  };
  auto store = OpenStore(so);
  if (!store.ok()) return store.status();
  data_store_ = *std::move(store);
  WarnIfStoreDirectoryShared(config_);
  std::string unavailable;
  auto pipeline = MakeFacePipeline(config_, &unavailable);
  if (!pipeline.ok()) return pipeline.status();
  if (*pipeline) {
    const auto& pc = (*pipeline)->config();
    spdlog::info("face pipeline: detector {}, identity {}, {} worker(s); store {} (schema v{})",
                 faces::DetectorName(pc.detector.kind), faces::IdentityPipelineName(pc.identity),
                 pc.workers, data_store_->Describe(), data_store_->schema_version());
    metrics_.AddModelInfo("face", faces::DetectorName(pc.detector.kind), "detector");
    metrics_.AddModelInfo("face", faces::IdentityPipelineName(pc.identity), "identity");
    metrics_.AddModelInfo("face", std::string(faces::NetBackendName(pc.detector.net_backend)),
                          "net_backend");
  } else {
    spdlog::warn("rubi.v1.Perception / rubi.v1.People answer FAILED_PRECONDITION: {}", unavailable);
  }
  const int workers = *pipeline
                          ? (*pipeline)->config().workers
                          : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  FaceEngineOptions options;
  options.max_pixels = config_.max_pixels;
  options.max_clock_skew = absl::Seconds(config_.max_clock_skew_seconds);
  options.store_thumbnails = config_.store_thumbnails;
  options.cluster_unknown = config_.cluster_unknown;
  options.unknown_retention = absl::Seconds(config_.unknown_retention_days * 86400.0);
  face_engine_ = std::make_unique<FaceEngine>(*std::move(pipeline), unavailable, data_store_.get(),
                                              &metrics_, clock_, options);
  // Frames are scheduled fairly across clients, at most limits.frame_queue
  // waiting (server/worker_pool.h).
  WorkerPoolOptions pool_options;
  pool_options.threads = workers;
  pool_options.max_queued = static_cast<size_t>(config_.frame_queue);
  pool_options.on_depth = [this](size_t n) { metrics_.SetFrameQueueDepth(n); };
  pool_ = std::make_unique<WorkerPool>(std::move(pool_options));
  metrics_.SetFrameQueueLimits(static_cast<size_t>(config_.frame_queue), workers);
  StreamEnv frame_streams;
  frame_streams.limits = stream_limits_.get();
  frame_streams.registry = &streams_;
  frame_streams.clock = clock_;
  frame_streams.idle_timeout = config_.frame_stream_idle_seconds > 0
                                   ? absl::Seconds(config_.frame_stream_idle_seconds)
                                   : absl::InfiniteDuration();
  perception_service_ = std::make_unique<PerceptionService>(
      face_engine_.get(), pool_.get(), &metrics_,
      config_.stream_drop_policy == "wait" ? v1::DROP_POLICY_WAIT : v1::DROP_POLICY_DROP_OLDEST,
      auth_.get(), frame_streams);
  people_service_ =
      std::make_unique<PeopleService>(face_engine_.get(), pool_.get(), &metrics_, auth_.get());
  ClassroomEngineOptions classroom_options;
  classroom_options.max_clock_skew = absl::Seconds(config_.max_clock_skew_seconds);
  classroom_options.max_activity_age = absl::Hours(24 * config_.max_activity_age_days);
  classroom_engine_ =
      std::make_unique<ClassroomEngine>(data_store_.get(), classroom_options, clock_);
  analytics_engine_ =
      std::make_unique<AnalyticsEngine>(data_store_.get(), config_.store_thumbnails);
  // Store-bound calls wait on the database, not the CPU: more threads than
  // cores, and apart from the frame pool so a dashboard query never queues
  // behind frames. PostgreSQL: one per pooled connection.
  query_pool_ = std::make_unique<WorkerPool>(
      config_.store_backend == "postgres" ? config_.postgres_pool_size : 4);
  classroom_service_ = std::make_unique<ClassroomService>(
      classroom_engine_.get(), query_pool_.get(), &metrics_, auth_.get());
  analytics_service_ = std::make_unique<AnalyticsService>(
      analytics_engine_.get(), query_pool_.get(), &metrics_, auth_.get());
  LifecycleOptions lifecycle;
  lifecycle.retention.sightings = absl::Seconds(config_.retention_sightings_days * 86400.0);
  lifecycle.retention.thumbnails = absl::Seconds(config_.retention_thumbnail_days * 86400.0);
  lifecycle.retention.unknown_descriptors = options.unknown_retention;
  lifecycle.retention.cluster_unknown = config_.cluster_unknown;
  // One part of an export stays well inside the largest message rubid sends.
  lifecycle.max_export_bytes =
      std::min<size_t>(size_t{4} << 20, static_cast<size_t>(config_.max_message_bytes) / 2);
  FaceEngine* faces = face_engine_.get();
  lifecycle.on_enrolment_changed = [faces] { faces->RefreshChangedClassrooms(); };
  lifecycle_engine_ =
      std::make_unique<LifecycleEngine>(data_store_.get(), &metrics_, clock_, std::move(lifecycle));
  admin_service_ = std::make_unique<AdminService>(lifecycle_engine_.get(), query_pool_.get(),
                                                  &metrics_, auth_.get());
  return absl::OkStatus();
}

RubidServer::RubidServer(const Config& config, std::unique_ptr<ModelRegistry> models,
                         const Clock* clock)
    : config_(config), models_(std::move(models)), clock_(clock) {}

absl::StatusOr<std::unique_ptr<RubidServer>> RubidServer::Start(
    const Config& config, std::unique_ptr<ModelRegistry> models, const Clock* clock) {
  if (absl::Status st = ValidateAuthExposure(config); !st.ok()) return st;
  auto server_credentials = MakeServerCredentials(config);
  if (!server_credentials.ok()) return server_credentials.status();
  auto s = std::unique_ptr<RubidServer>(new RubidServer(config, std::move(models), clock));
  if (!config.credentials_file.empty()) {
    auto auth = Authenticator::FromFile(config.credentials_file, &s->metrics_);
    if (!auth.ok()) return auth.status();
    s->auth_ = *std::move(auth);
    int per_role[3] = {0, 0, 0};
    for (const Credential& c : s->auth_->credentials()) ++per_role[static_cast<int>(c.role)];
    spdlog::info("credentials: {} from {} (robot {}, teacher {}, admin {})",
                 s->auth_->credentials().size(), config.credentials_file, per_role[0], per_role[1],
                 per_role[2]);
  } else {
    s->auth_ = Authenticator::Open();
    spdlog::warn(
        "no credentials file (auth.credentials_file): every caller that reaches {} may read and "
        "change face data{}",
        config.listen,
        IsLoopbackListen(config.listen) ? " (loopback only)" : " (auth.allow_unauthenticated)");
  }
  s->metrics_.SetModelsLoaded(static_cast<int>(s->models_->models().size()));
  for (const auto& model : s->models_->models()) {
    s->metrics_.AddModelInfo(
        "object", model->name,
        absl::StrCat(model->num_labels(), " labels, ",
                     s->models_->ImageModel(model->name) ? "images" : "beliefs"));
  }
  if (!config.metrics_listen.empty()) {
    if (absl::Status st = s->metrics_.Serve(config.metrics_listen); !st.ok()) return st;
  }

  EpisodeStoreOptions store_options;
  store_options.idle_timeout = absl::Seconds(config.idle_timeout_seconds);
  store_options.capacity = static_cast<size_t>(config.max_episodes);
  store_options.tombstones = static_cast<size_t>(config.tombstones);
  store_options.per_owner = static_cast<size_t>(config.episodes_per_client);
  s->stream_limits_ = std::make_unique<StreamLimits>(config.streams_per_client);
  s->store_ = std::make_unique<EpisodeStore>(store_options, clock, s->metrics_.StoreHooks());
  s->handlers_ = std::make_unique<Handlers>(s->models_.get(), s->store_.get(), &s->metrics_, clock,
                                            config.default_max_steps, config.max_pixels);
  StreamEnv episode_streams;
  episode_streams.limits = s->stream_limits_.get();
  episode_streams.registry = &s->streams_;
  episode_streams.clock = clock;
  episode_streams.idle_timeout = store_options.idle_timeout;
  s->service_ = std::make_unique<ActiveRecognitionService>(s->handlers_.get(), &s->metrics_,
                                                           s->auth_.get(), episode_streams);
  if (absl::Status st = s->StartFaces(); !st.ok()) return st;

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.listen, *server_credentials, &s->port_);
  // gRPC enables SO_REUSEPORT by default, which would let a second rubid
  // silently share a busy port; a busy port must be a startup error.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // Health and reflection are the only synchronous services (everything of
  // rubi's is on the callback API) and see little traffic; one completion
  // queue and few pollers keep their threads from competing with the
  // callback services' for wake-ups.
  builder.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::NUM_CQS, 1);
  builder.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::MIN_POLLERS, 1);
  builder.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::MAX_POLLERS, 2);
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(config.max_message_bytes));
  builder.RegisterService(s->service_.get());
  builder.RegisterService(s->perception_service_.get());
  builder.RegisterService(s->people_service_.get());
  builder.RegisterService(s->classroom_service_.get());
  builder.RegisterService(s->analytics_service_.get());
  builder.RegisterService(s->admin_service_.get());
  s->server_ = builder.BuildAndStart();
  if (!s->server_ || s->port_ == 0) {
    s->server_.reset();
    return absl::UnavailableError(absl::StrFormat(
        "cannot listen for gRPC on %s: the address is invalid or the port is busy; set "
        "`listen` / --listen to another host:port (port 0 picks a free one)",
        config.listen));
  }
  grpc::HealthCheckServiceInterface* health = s->server_->GetHealthCheckService();
  if (health != nullptr) {
    health->SetServingStatus(true);
    health->SetServingStatus(kServiceName, true);
    // NOT_SERVING tells a robot the face services exist but cannot work here.
    health->SetServingStatus("rubi.v1.Perception", s->face_engine_->available());
    health->SetServingStatus("rubi.v1.People", true);
  }
  RubidServer* raw = s.get();
  s->reaper_ = std::thread([raw] { raw->ReaperLoop(); });
  s->identity_refresher_ = std::thread([raw] { raw->IdentityRefreshLoop(); });
  s->retention_ = std::thread([raw] { raw->RetentionLoop(); });
  return s;
}

void RubidServer::ReaperLoop() {
  // Every second, or four times per idle timeout when that is shorter, so a
  // stream ends within a quarter of its timeout after it expired.
  absl::Duration shortest = absl::Seconds(config_.idle_timeout_seconds);
  if (config_.frame_stream_idle_seconds > 0) {
    shortest = std::min(shortest, absl::Seconds(config_.frame_stream_idle_seconds));
  }
  const absl::Duration every = std::clamp(shortest / 4, absl::Milliseconds(10), absl::Seconds(1));
  while (!stop_reaper_.WaitForNotificationWithTimeout(every)) {
    size_t expired = store_->Sweep();
    if (expired > 0) spdlog::debug("expired {} idle episode(s)", expired);
    streams_.Sweep(clock_->Now());
  }
}

// Separate from the reaper: a store query may wait for an unreachable
// database (connect timeout) and must not delay episode expiry.
void RubidServer::IdentityRefreshLoop() {
  const absl::Duration every = absl::Seconds(config_.identity_refresh_seconds);
  while (!stop_reaper_.WaitForNotificationWithTimeout(every)) {
    const int rebuilt = face_engine_->RefreshChangedClassrooms();
    if (rebuilt > 0) spdlog::debug("identity: rebuilt {} classroom(s) changed elsewhere", rebuilt);
  }
}

// The first run one interval after startup (a restart does not purge at
// once); a failure is logged and retried at the next interval.
void RubidServer::RetentionLoop() {
  const absl::Duration every = absl::Seconds(config_.retention_purge_interval_seconds);
  while (!stop_reaper_.WaitForNotificationWithTimeout(every)) {
    auto purged = lifecycle_engine_->RunRetention(kRetentionActor, /*scheduled=*/true);
    if (!purged.ok()) {
      spdlog::error("retention purge failed (retried in {} s): {}",
                    config_.retention_purge_interval_seconds,
                    std::string(purged.status().message()));
    }
  }
}

void RubidServer::Shutdown() {
  if (shut_down_) return;
  shut_down_ = true;
  if (server_) {
    if (auto* health = server_->GetHealthCheckService()) health->SetServingStatus(false);
    server_->Shutdown(
        std::chrono::system_clock::now() +
        std::chrono::milliseconds(static_cast<int64_t>(config_.shutdown_grace_seconds * 1000)));
    server_->Wait();
  }
  // Every call has finished; the pool drains its (now empty) queue and joins
  // before the engine and store it uses go away.
  pool_.reset();
  query_pool_.reset();
  stop_reaper_.Notify();
  if (reaper_.joinable()) reaper_.join();
  if (identity_refresher_.joinable()) identity_refresher_.join();
  if (retention_.joinable()) retention_.join();
}

RubidServer::~RubidServer() { Shutdown(); }

absl::Status WritePortFile(const std::string& path, int port) {
  std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << port << "\n";
    out.close();
    if (!out) return absl::UnavailableError(absl::StrFormat("cannot write port file %s", tmp));
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    return absl::UnavailableError(
        absl::StrFormat("cannot rename %s to %s: %s", tmp, path, ec.message()));
  }
  return absl::OkStatus();
}

}  // namespace rubi::server
