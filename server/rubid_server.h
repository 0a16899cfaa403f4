// RubidServer: a running rubid - models, episode store, metrics, the gRPC
// server with health checking and reflection, and the reaper thread that
// expires idle episodes; plus the face services (rubi.v1.Perception and
// rubi.v1.People: FacePipeline, FaceEngine, WorkerPool), rubi.v1.Classroom and rubi.v1.Analytics
// (their engines on a second, store-bound WorkerPool), all over one Store (server/store/store.h:
// SQLite or PostgreSQL, store.backend), and the thread that refreshes identity caches from
// enrolments made through other replicas. main.cc runs one; tests run one in-process (with a
// FakeClock) on 127.0.0.1:0.
//
// Start() fails (no half-started server) when the address cannot be bound,
// the metrics port is busy, the credentials file is unreadable or invalid, or
// there is none and `listen` is not loopback (ValidateAuthExposure), or a TLS file fails its
// checks (server/tls_files.h). With tls.cert_file it serves TLS only (mutual TLS with
// tls.client_ca_file); a plaintext client's handshake fails. Shutdown() marks health
// NOT_SERVING, gives in-flight calls `shutdown_grace_seconds`, then cancels the rest; it is
// idempotent and also run by the destructor.
#ifndef RUBI_SERVER_RUBID_SERVER_H_
#define RUBI_SERVER_RUBID_SERVER_H_

#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/synchronization/notification.h"
#include "grpcpp/grpcpp.h"
#include "server/active_recognition_service.h"
#include "server/admin_service.h"
#include "server/analytics_engine.h"
#include "server/analytics_service.h"
#include "server/auth.h"
#include "server/classroom_engine.h"
#include "server/classroom_service.h"
#include "server/clock.h"
#include "server/config.h"
#include "server/episode_store.h"
#include "server/face_engine.h"
#include "server/handlers.h"
#include "server/lifecycle_engine.h"
#include "server/metrics.h"
#include "server/model_registry.h"
#include "server/perception_service.h"
#include "server/store/store.h"
#include "server/stream_registry.h"
#include "server/worker_pool.h"

namespace rubi::server {

class RubidServer {
 public:
  static absl::StatusOr<std::unique_ptr<RubidServer>> Start(
      const Config& config, std::unique_ptr<ModelRegistry> models,
      const Clock* clock = SystemClock::Get());
  ~RubidServer();

  int port() const { return port_; }
  int metrics_port() const { return metrics_.port(); }
  Metrics& metrics() { return metrics_; }
  EpisodeStore& store() { return *store_; }
  Store& data_store() { return *data_store_; }
  // Open streams under the idle sweep; waiting frames (tests).
  size_t open_streams() const { return streams_.size(); }
  size_t frames_queued() const { return pool_ ? pool_->queued() : 0; }
  FaceEngine& face_engine() { return *face_engine_; }
  LifecycleEngine& lifecycle_engine() { return *lifecycle_engine_; }
  const ModelRegistry& models() const { return *models_; }
  const Authenticator& auth() const { return *auth_; }

  void Shutdown();

 private:
  RubidServer(const Config& config, std::unique_ptr<ModelRegistry> models, const Clock* clock);
  void ReaperLoop();
  void IdentityRefreshLoop();
  // The scheduled retention purge (docs/data-lifecycle.md).
  void RetentionLoop();
  absl::Status StartFaces();

  Config config_;
  std::unique_ptr<ModelRegistry> models_;
  const Clock* clock_;
  Metrics metrics_;
  std::unique_ptr<Authenticator> auth_;
  // Per-client stream caps and the idle sweep of open streams
  // (server/stream_registry.h); outlive every stream reactor.
  std::unique_ptr<StreamLimits> stream_limits_;
  StreamRegistry streams_;
  std::unique_ptr<EpisodeStore> store_;
  std::unique_ptr<Handlers> handlers_;
  std::unique_ptr<ActiveRecognitionService> service_;
  std::unique_ptr<Store> data_store_;
  std::unique_ptr<FaceEngine> face_engine_;
  std::unique_ptr<ClassroomEngine> classroom_engine_;
  std::unique_ptr<AnalyticsEngine> analytics_engine_;
  std::unique_ptr<LifecycleEngine> lifecycle_engine_;
  std::unique_ptr<WorkerPool> pool_;        // frames, enrolment (CPU-bound)
  std::unique_ptr<WorkerPool> query_pool_;  // Classroom and Analytics (store-bound)
  std::unique_ptr<PerceptionService> perception_service_;
  std::unique_ptr<PeopleService> people_service_;
  std::unique_ptr<ClassroomService> classroom_service_;
  std::unique_ptr<AnalyticsService> analytics_service_;
  std::unique_ptr<AdminService> admin_service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  absl::Notification stop_reaper_;
  std::thread reaper_;
  std::thread identity_refresher_;
  std::thread retention_;
  bool shut_down_ = false;
};

// The face pipeline the configuration asks for. Null with `*unavailable`
// set when faces are disabled, or when faces.enabled is auto and the face-api
// weights are missing; an error when they are required but missing or fail
// to load.
absl::StatusOr<std::unique_ptr<faces::FacePipeline>> MakeFacePipeline(const Config& config,
                                                                      std::string* unavailable);

// Writes `port` followed by a newline to `path` via a temporary file and a
// rename, so a reader never sees a partial number.
absl::Status WritePortFile(const std::string& path, int port);

}  // namespace rubi::server

#endif  // RUBI_SERVER_RUBID_SERVER_H_
