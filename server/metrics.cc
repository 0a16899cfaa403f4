#include "server/metrics.h"

#include <exception>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "prometheus/text_serializer.h"

namespace rubi::server {
namespace {

// gRPC and absl share status code values and names.
std::string CodeName(int code) {
  return absl::StatusCodeToString(static_cast<absl::StatusCode>(code));
}

}  // namespace

const char* MethodName(Method method) {
  switch (method) {
    case Method::kStartEpisode:
      return "StartEpisode";
    case Method::kObserve:
      return "Observe";
    case Method::kEndEpisode:
      return "EndEpisode";
    case Method::kGetModelInfo:
      return "GetModelInfo";
    case Method::kStreamEpisode:
      return "StreamEpisode";
    case Method::kAnalyzeFrame:
      return "AnalyzeFrame";
    case Method::kStreamFrames:
      return "StreamFrames";
    case Method::kEnrollPerson:
      return "EnrollPerson";
    case Method::kAddImages:
      return "AddImages";
    case Method::kListPeople:
      return "ListPeople";
    case Method::kDeletePerson:
      return "DeletePerson";
    case Method::kRelabel:
      return "Relabel";
    case Method::kListUnknownClusters:
      return "ListUnknownClusters";
    case Method::kLabelCluster:
      return "LabelCluster";
    case Method::kStartActivity:
      return "StartActivity";
    case Method::kEndActivity:
      return "EndActivity";
    case Method::kListActivities:
      return "ListActivities";
    case Method::kGetRubiGram:
      return "GetRubiGram";
    case Method::kGetActivityPreferences:
      return "GetActivityPreferences";
    case Method::kCompareWithRatings:
      return "CompareWithRatings";
    case Method::kGetExpressionTimeline:
      return "GetExpressionTimeline";
    case Method::kGetPersonSummary:
      return "GetPersonSummary";
    case Method::kGetFaceThumbnail:
      return "GetFaceThumbnail";
    case Method::kPurgeExpired:
      return "PurgeExpired";
    case Method::kPurgeClassroom:
      return "PurgeClassroom";
    case Method::kExportPerson:
      return "ExportPerson";
    case Method::kListAuditLog:
      return "ListAuditLog";
  }
  return "unknown";
}

FrameOutcome FrameOutcomeOf(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kOk:
      return FrameOutcome::kOk;
    case absl::StatusCode::kInvalidArgument:
      return FrameOutcome::kInvalidArgument;
    case absl::StatusCode::kResourceExhausted:
      return FrameOutcome::kResourceExhausted;
    case absl::StatusCode::kFailedPrecondition:
      return FrameOutcome::kFailedPrecondition;
    case absl::StatusCode::kDeadlineExceeded:
      return FrameOutcome::kDeadlineExceeded;
    case absl::StatusCode::kCancelled:
      return FrameOutcome::kCancelled;
    default:
      return FrameOutcome::kInternal;
  }
}

Metrics::Metrics() : registry_(std::make_shared<prometheus::Registry>()) {
  auto& requests = prometheus::BuildCounter()
                       .Name("rubi_rpc_requests_total")
                       .Help("Finished RPCs by method and gRPC status code (a stream counts once)")
                       .Register(*registry_);
  auto& duration = prometheus::BuildHistogram()
                       .Name("rubi_rpc_duration_seconds")
                       .Help("Server time per RPC; for StreamEpisode the stream's lifetime")
                       .Register(*registry_);
  // Unary handlers take tens of microseconds; streams last seconds.
  const prometheus::Histogram::BucketBoundaries buckets = {
      25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3,
      50e-3, 0.1,   0.25,   0.5,    1,      2.5,  5,      10,   30,    60};
  for (int m = 0; m < kNumMethods; ++m) {
    const char* method = MethodName(static_cast<Method>(m));
    for (int c = 0; c < kNumCodes; ++c) {
      requests_[m][c] = &requests.Add({{"method", method}, {"code", CodeName(c)}});
    }
    duration_[m] = &duration.Add({{"method", method}}, buckets);
  }
  active_ = &prometheus::BuildGauge()
                 .Name("rubi_episodes_active")
                 .Help("Open episodes")
                 .Register(*registry_)
                 .Add({});
  started_ = &prometheus::BuildCounter()
                  .Name("rubi_episodes_started_total")
                  .Help("Episodes started")
                  .Register(*registry_)
                  .Add({});
  auto& ended = prometheus::BuildCounter()
                    .Name("rubi_episodes_ended_total")
                    .Help("Episodes closed, by reason")
                    .Register(*registry_);
  for (EndReason r : {EndReason::kEnded, EndReason::kExpired, EndReason::kStreamClosed}) {
    ended_[static_cast<int>(r)] = &ended.Add({{"reason", EndReasonName(r)}});
  }
  auto& observations = prometheus::BuildCounter()
                           .Name("rubi_observations_total")
                           .Help("Observations applied, by belief update")
                           .Register(*registry_);
  for (aor::BeliefUpdateKind k :
       {aor::BeliefUpdateKind::kNaiveBayes, aor::BeliefUpdateKind::kDirichlet}) {
    observations_[static_cast<int>(k)] =
        &observations.Add({{"belief_update", aor::BeliefUpdateName(k)}});
  }
  models_loaded_ = &prometheus::BuildGauge()
                        .Name("rubi_models_loaded")
                        .Help("Object models served")
                        .Register(*registry_)
                        .Add({});

  auto& frames = prometheus::BuildCounter()
                     .Name("rubi_frames_total")
                     .Help("Frames analysed (AnalyzeFrame and StreamFrames), by outcome")
                     .Register(*registry_);
  constexpr const char* kOutcomes[kNumFrameOutcomes] = {
      "ok",       "invalid_argument",  "resource_exhausted", "failed_precondition",
      "internal", "deadline_exceeded", "cancelled"};
  for (int i = 0; i < kNumFrameOutcomes; ++i) frames_[i] = &frames.Add({{"outcome", kOutcomes[i]}});
  faces_ = &prometheus::BuildCounter()
                .Name("rubi_faces_total")
                .Help("Faces analysed in frames")
                .Register(*registry_)
                .Add({});
  auto& stages = prometheus::BuildHistogram()
                     .Name("rubi_frame_stage_seconds")
                     .Help("Time per frame analysis stage")
                     .Register(*registry_);
  const prometheus::Histogram::BucketBoundaries stage_buckets = {
      1e-4, 2.5e-4, 5e-4, 1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3, 50e-3, 0.1, 0.25, 0.5, 1, 2.5};
  constexpr const char* kStages[kNumFrameStages] = {"decode",     "detect", "landmarks", "identity",
                                                    "expression", "store",  "total"};
  for (int i = 0; i < kNumFrameStages; ++i) {
    stages_[i] = &stages.Add({{"stage", kStages[i]}}, stage_buckets);
  }
  stream_dropped_ = &prometheus::BuildCounter()
                         .Name("rubi_stream_frames_dropped_total")
                         .Help("StreamFrames frames replaced by a newer one (DROP_OLDEST)")
                         .Register(*registry_)
                         .Add({});
  people_enrolled_ = &prometheus::BuildGauge()
                          .Name("rubi_people_enrolled")
                          .Help("Enrolled people, all classrooms")
                          .Register(*registry_)
                          .Add({});
  auto& denied = prometheus::BuildCounter()
                     .Name("rubi_auth_denied_total")
                     .Help("Calls refused by the credentials check, by reason")
                     .Register(*registry_);
  constexpr const char* kReasons[kNumAuthDenials] = {"missing", "unknown_token", "role"};
  for (int i = 0; i < kNumAuthDenials; ++i)
    auth_denied_[i] = &denied.Add({{"reason", kReasons[i]}});
  auto& purged = prometheus::BuildCounter()
                     .Name("rubi_purged_rows_total")
                     .Help("Rows removed by the retention purge and Admin purges, by kind")
                     .Register(*registry_);
  constexpr const char* kPurgedKinds[kNumPurged] = {"sightings", "thumbnails", "unknown_faces",
                                                    "people",    "features",   "activities"};
  for (int i = 0; i < kNumPurged; ++i) purged_[i] = &purged.Add({{"what", kPurgedKinds[i]}});
  frames_shed_ = &prometheus::BuildCounter()
                      .Name("rubi_frames_shed_total")
                      .Help(
                          "Frames refused RESOURCE_EXHAUSTED because limits.frame_queue frames "
                          "were waiting (the replica is overloaded)")
                      .Register(*registry_)
                      .Add({});
  frame_queue_depth_ = &prometheus::BuildGauge()
                            .Name("rubi_frame_queue_depth")
                            .Help("Frames and enrolments waiting for a frame worker")
                            .Register(*registry_)
                            .Add({});
  frame_queue_limit_ = &prometheus::BuildGauge()
                            .Name("rubi_frame_queue_limit")
                            .Help("limits.frame_queue: waiting frames past which frames are shed")
                            .Register(*registry_)
                            .Add({});
  frame_workers_ = &prometheus::BuildGauge()
                        .Name("rubi_frame_workers")
                        .Help("Threads analysing frames")
                        .Register(*registry_)
                        .Add({});
  model_info_ = &prometheus::BuildGauge()
                     .Name("rubi_model_info")
                     .Help(
                         "1 per loaded model part: object (AOR) models and the face pipeline's "
                         "detector, identity and net backend")
                     .Register(*registry_);
  auto& commit_seconds = prometheus::BuildHistogram()
                             .Name("rubi_store_commit_seconds")
                             .Help("One sightings transaction (group commit), BEGIN to COMMIT")
                             .Register(*registry_);
  auto& commit_rows = prometheus::BuildCounter()
                          .Name("rubi_store_commit_rows_total")
                          .Help("Sightings rows written by those transactions")
                          .Register(*registry_);
  auto& commit_failures = prometheus::BuildCounter()
                              .Name("rubi_store_commit_failures_total")
                              .Help("Sightings transactions in which a submission failed")
                              .Register(*registry_);
  // An fsync is ~1-10 ms; PostgreSQL over a LAN adds round trips.
  const prometheus::Histogram::BucketBoundaries commit_buckets = {
      250e-6, 500e-6, 1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3, 50e-3, 0.1, 0.25, 0.5, 1, 2.5, 5};
  const char* backends[] = {"sqlite", "postgres"};
  for (int b = 0; b < 2; ++b) {
    store_commit_[b].seconds = &commit_seconds.Add({{"backend", backends[b]}}, commit_buckets);
    store_commit_[b].rows = &commit_rows.Add({{"backend", backends[b]}});
    store_commit_[b].failures = &commit_failures.Add({{"backend", backends[b]}});
  }
  auto& limited = prometheus::BuildCounter()
                      .Name("rubi_client_limit_refused_total")
                      .Help("Streams and episodes refused by the per-client caps, by limit")
                      .Register(*registry_);
  client_limit_refused_[static_cast<int>(ClientLimit::kStreams)] =
      &limited.Add({{"limit", "streams"}});
  client_limit_refused_[static_cast<int>(ClientLimit::kEpisodes)] =
      &limited.Add({{"limit", "episodes"}});
  auto& idle = prometheus::BuildCounter()
                   .Name("rubi_streams_idle_closed_total")
                   .Help("Streams ended because no message arrived for their idle timeout")
                   .Register(*registry_);
  streams_idle_closed_[static_cast<int>(IdleStream::kEpisode)] = &idle.Add({{"stream", "episode"}});
  streams_idle_closed_[static_cast<int>(IdleStream::kFrames)] = &idle.Add({{"stream", "frames"}});
}

Metrics::~Metrics() = default;

void Metrics::FrameDone(FrameOutcome outcome) { frames_[static_cast<int>(outcome)]->Increment(); }
void Metrics::Faces(int n) { faces_->Increment(n); }
void Metrics::Stage(FrameStage stage, double seconds) {
  stages_[static_cast<int>(stage)]->Observe(seconds);
}
void Metrics::StreamFramesDropped(int n) { stream_dropped_->Increment(n); }
void Metrics::AuthDenied(AuthDenial reason) { auth_denied_[static_cast<int>(reason)]->Increment(); }
void Metrics::RowsPurged(Purged what, int64_t n) {
  if (n > 0) purged_[static_cast<int>(what)]->Increment(static_cast<double>(n));
}
void Metrics::FrameShed() { frames_shed_->Increment(); }
void Metrics::SetFrameQueueDepth(size_t n) { frame_queue_depth_->Set(static_cast<double>(n)); }
void Metrics::SetFrameQueueLimits(size_t limit, int workers) {
  frame_queue_limit_->Set(static_cast<double>(limit));
  frame_workers_->Set(workers);
}
void Metrics::AddModelInfo(const std::string& kind, const std::string& name,
                           const std::string& detail) {
  model_info_->Add({{"kind", kind}, {"name", name}, {"detail", detail}}).Set(1);
}
void Metrics::StoreCommitted(std::string_view backend, absl::Duration elapsed, size_t rows,
                             bool ok) {
  const StoreCommitSeries& s = store_commit_[backend == "postgres" ? 1 : 0];
  s.seconds->Observe(absl::ToDoubleSeconds(elapsed));
  s.rows->Increment(static_cast<double>(rows));
  if (!ok) s.failures->Increment();
}
void Metrics::ClientLimitRefused(ClientLimit limit) {
  client_limit_refused_[static_cast<int>(limit)]->Increment();
}
void Metrics::StreamIdleClosed(IdleStream stream) {
  streams_idle_closed_[static_cast<int>(stream)]->Increment();
}
void Metrics::SetPeopleEnrolled(int64_t n) { people_enrolled_->Set(static_cast<double>(n)); }

absl::Status Metrics::Serve(const std::string& listen) {
  try {
    exposer_ = std::make_unique<prometheus::Exposer>(listen);
  } catch (const std::exception& e) {
    return absl::UnavailableError(absl::StrFormat(
        "cannot serve metrics on %s (%s); is the port busy? Set metrics_listen to another "
        "address or \"\" to disable",
        listen, e.what()));
  }
  exposer_->RegisterCollectable(registry_);
  return absl::OkStatus();
}

int Metrics::port() const {
  if (!exposer_) return 0;
  auto ports = exposer_->GetListeningPorts();
  return ports.empty() ? 0 : ports.front();
}

void Metrics::RecordRpc(Method method, grpc::StatusCode code, absl::Duration elapsed) {
  int m = static_cast<int>(method);
  int c = static_cast<int>(code);
  if (c < 0 || c >= kNumCodes) c = static_cast<int>(grpc::StatusCode::UNKNOWN);
  requests_[m][c]->Increment();
  duration_[m]->Observe(absl::ToDoubleSeconds(elapsed));
}

void Metrics::EpisodeStarted() {
  started_->Increment();
  active_->Increment();
}

void Metrics::EpisodeEnded(EndReason reason) {
  ended_[static_cast<int>(reason)]->Increment();
  active_->Decrement();
}

void Metrics::Observation(aor::BeliefUpdateKind kind) {
  observations_[static_cast<int>(kind)]->Increment();
}

void Metrics::SetModelsLoaded(int n) { models_loaded_->Set(n); }

std::string Metrics::Scrape() const {
  prometheus::TextSerializer serializer;
  return serializer.Serialize(registry_->Collect());
}

EpisodeStoreHooks Metrics::StoreHooks() {
  EpisodeStoreHooks hooks;
  hooks.on_start = [this] { EpisodeStarted(); };
  hooks.on_end = [this](EndReason reason) { EpisodeEnded(reason); };
  hooks.on_owner_limit = [this] { ClientLimitRefused(ClientLimit::kEpisodes); };
  return hooks;
}

}  // namespace rubi::server
