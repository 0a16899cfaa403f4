// Metrics: rubid's Prometheus series (all prefixed rubi_), served on
// metrics_listen by prometheus-cpp's Exposer when that is non-empty.
//
//   rubi_rpc_requests_total{method,code}      finished RPCs (a stream counts once)
//   rubi_rpc_duration_seconds{method}         handler time; a stream's lifetime
//   rubi_episodes_active                      open episodes
//   rubi_episodes_started_total
//   rubi_episodes_ended_total{reason}         ended | expired | stream_closed
//   rubi_observations_total{belief_update}    naive_bayes | dirichlet
//   rubi_models_loaded
//   rubi_model_info{kind,name,detail}         1 per loaded model part: kind object (an
//                                             AOR model; detail "<labels> labels,
//                                             beliefs" or "..., images") or face (name the
//                                             detector / identity / net backend in use;
//                                             detail which of the three)
//   rubi_frames_total{outcome}                analysed frames: ok | invalid_argument |
//                                             resource_exhausted | failed_precondition | internal |
//                                             deadline_exceeded | cancelled (not analysed, or
//                                             analysed and not stored: server/frame_call.h)
//   rubi_frames_shed_total                    frames refused because limits.frame_queue frames
//                                             were waiting (RESOURCE_EXHAUSTED, overloaded)
//   rubi_frame_queue_depth                    frames (and enrolments) waiting for a worker
//   rubi_frame_queue_limit                    limits.frame_queue: the depth past which frames shed
//   rubi_frame_workers                        threads analysing frames
//   rubi_store_commit_seconds{backend}        one sightings transaction (group commit,
//                                             server/store/sighting_writer.h), BEGIN to COMMIT
//   rubi_store_commit_rows_total{backend}     sightings rows those transactions held
//   rubi_store_commit_failures_total{backend} transactions in which a submission failed
//   rubi_client_limit_refused_total{limit}    streams | episodes refused by the per-client caps
//   rubi_streams_idle_closed_total{stream}    episode | frames streams ended after no message
//                                             for their idle timeout
//   rubi_faces_total                          faces analysed
//   rubi_frame_stage_seconds{stage}           decode | detect | landmarks | identity |
//                                             expression | store | total
//   rubi_stream_frames_dropped_total          StreamFrames frames replaced (DROP_OLDEST)
//   rubi_people_enrolled                      enrolled people, all classrooms
//   rubi_auth_denied_total{reason}            calls refused by server/auth.h: missing |
//                                             unknown_token | role
//   rubi_purged_rows_total{what}              rows removed by retention and purges
//                                             (docs/data-lifecycle.md): sightings |
//                                             thumbnails | unknown_faces | people | features |
//                                             activities
//
// Every labelled child is created in the constructor and cached, so the hot
// path is an atomic add with no hashing; label values come from fixed sets
// (never episode ids or client-supplied strings). Thread-safe.
#ifndef RUBI_SERVER_METRICS_H_
#define RUBI_SERVER_METRICS_H_

#include <array>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "grpcpp/support/status.h"
#include "models/aor/belief.h"
#include "prometheus/counter.h"
#include "prometheus/exposer.h"
#include "prometheus/gauge.h"
#include "prometheus/histogram.h"
#include "prometheus/registry.h"
#include "server/episode_store.h"

namespace rubi::server {

enum class Method {
  kStartEpisode,
  kObserve,
  kEndEpisode,
  kGetModelInfo,
  kStreamEpisode,
  kAnalyzeFrame,
  kStreamFrames,
  kEnrollPerson,
  kAddImages,
  kListPeople,
  kDeletePerson,
  kRelabel,
  kListUnknownClusters,
  kLabelCluster,
  kStartActivity,
  kEndActivity,
  kListActivities,
  kGetRubiGram,
  kGetActivityPreferences,
  kCompareWithRatings,
  kGetExpressionTimeline,
  kGetPersonSummary,
  kGetFaceThumbnail,
  kPurgeExpired,
  kPurgeClassroom,
  kExportPerson,
  kListAuditLog,
};
inline constexpr int kNumMethods = 27;
const char* MethodName(Method method);

enum class FrameOutcome {
  kOk,
  kInvalidArgument,
  kResourceExhausted,
  kFailedPrecondition,
  kInternal,
  kDeadlineExceeded,
  kCancelled,
};
inline constexpr int kNumFrameOutcomes = 7;
FrameOutcome FrameOutcomeOf(absl::StatusCode code);

enum class AuthDenial { kMissing, kUnknownToken, kRole };
inline constexpr int kNumAuthDenials = 3;

enum class Purged { kSightings, kThumbnails, kUnknownFaces, kPeople, kFeatures, kActivities };
inline constexpr int kNumPurged = 6;

enum class ClientLimit { kStreams, kEpisodes };
enum class IdleStream { kEpisode, kFrames };

enum class FrameStage { kDecode, kDetect, kLandmarks, kIdentity, kExpression, kStore, kTotal };
inline constexpr int kNumFrameStages = 7;

class Metrics {
 public:
  Metrics();
  ~Metrics();

  // Starts serving /metrics on `listen` ("host:port", port 0 picks one).
  // UNAVAILABLE when the address cannot be bound.
  absl::Status Serve(const std::string& listen);
  // The bound metrics port, 0 when not serving.
  int port() const;

  void RecordRpc(Method method, grpc::StatusCode code, absl::Duration elapsed);
  void EpisodeStarted();
  void EpisodeEnded(EndReason reason);
  void Observation(aor::BeliefUpdateKind kind);
  void SetModelsLoaded(int n);
  void FrameDone(FrameOutcome outcome);
  void Faces(int n);
  void Stage(FrameStage stage, double seconds);
  void StreamFramesDropped(int n);
  void SetPeopleEnrolled(int64_t n);
  void AuthDenied(AuthDenial reason);
  void RowsPurged(Purged what, int64_t n);
  void FrameShed();
  void SetFrameQueueDepth(size_t n);
  // Set once at startup.
  void SetFrameQueueLimits(size_t limit, int workers);
  // One series per call, value 1 (label values come from the daemon's own
  // configuration, never from a request).
  void AddModelInfo(const std::string& kind, const std::string& name, const std::string& detail);
  // `backend` is "sqlite" or "postgres".
  void StoreCommitted(std::string_view backend, absl::Duration elapsed, size_t rows, bool ok);
  void ClientLimitRefused(ClientLimit limit);
  void StreamIdleClosed(IdleStream stream);

  // Text exposition format, as /metrics would serve it.
  std::string Scrape() const;
  // Hooks that keep the episode gauges and counters in step with the store.
  EpisodeStoreHooks StoreHooks();

 private:
  static constexpr int kNumCodes = 17;  // grpc::StatusCode 0..16
  std::shared_ptr<prometheus::Registry> registry_;
  std::unique_ptr<prometheus::Exposer> exposer_;
  std::array<std::array<prometheus::Counter*, kNumCodes>, kNumMethods> requests_{};
  std::array<prometheus::Histogram*, kNumMethods> duration_{};
  prometheus::Gauge* active_ = nullptr;
  prometheus::Counter* started_ = nullptr;
  std::array<prometheus::Counter*, 3> ended_{};
  std::array<prometheus::Counter*, 2> observations_{};
  prometheus::Gauge* models_loaded_ = nullptr;
  std::array<prometheus::Counter*, kNumFrameOutcomes> frames_{};
  prometheus::Counter* faces_ = nullptr;
  std::array<prometheus::Histogram*, kNumFrameStages> stages_{};
  prometheus::Counter* stream_dropped_ = nullptr;
  prometheus::Gauge* people_enrolled_ = nullptr;
  std::array<prometheus::Counter*, kNumAuthDenials> auth_denied_{};
  std::array<prometheus::Counter*, kNumPurged> purged_{};
  prometheus::Counter* frames_shed_ = nullptr;
  prometheus::Gauge* frame_queue_depth_ = nullptr;
  prometheus::Gauge* frame_queue_limit_ = nullptr;
  prometheus::Gauge* frame_workers_ = nullptr;
  prometheus::Family<prometheus::Gauge>* model_info_ = nullptr;
  struct StoreCommitSeries {
    prometheus::Histogram* seconds = nullptr;
    prometheus::Counter* rows = nullptr;
    prometheus::Counter* failures = nullptr;
  };
  std::array<StoreCommitSeries, 2> store_commit_{};  // sqlite, postgres
  std::array<prometheus::Counter*, 2> client_limit_refused_{};
  std::array<prometheus::Counter*, 2> streams_idle_closed_{};
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_METRICS_H_
