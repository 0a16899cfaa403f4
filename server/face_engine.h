// FaceEngine: the transport-independent body of rubi.v1.Perception and
// rubi.v1.People. The reactors (perception_service.cc, perception_stream.cc,
// people_service.cc) call it from the WorkerPool, never from gRPC threads:
//
//   AnalyzeFrame: validate ids and capture time -> DecodeImage (header limits
//     first) -> the classroom's IdentityClassifier snapshot -> FacePipeline::
//     Analyze -> the frame's sightings to the store's group commit
//     (Store::AddSightingsAsync); the answer is produced only after the
//     transaction holding them committed, so it is durable. The pool thread
//     does not wait for the fsync: it returns to analyse the next frame, and
//     frames finishing meanwhile (other streams, AnalyzeFrame calls) share
//     the next transaction.
//   EnrollPerson / AddImages: decode + EnrollmentFeature for every image
//     first, then one transaction (all or nothing), then the classroom's
//     classifier is rebuilt from the store.
//   ListUnknownClusters / LabelCluster: the stored descriptors of unknown
//     faces (faces.cluster_unknown) clustered with cannot-link per frame;
//     labelling relabels the sightings and enrols their descriptors, then
//     rebuilds the classifier like an enrolment.
//   DeletePerson / Relabel / ListPeople: store operations (work even when the
//     face models are not installed, so data can always be deleted).
//
// Classifier snapshots: one shared_ptr<const IdentityClassifier> per
// classroom, loaded from the store on first use and rebuilt after every
// enrolment change made here; a frame keeps the snapshot it started with.
// Changes made by another rubid sharing the store (replicas on one
// PostgreSQL) are learnt by RefreshChangedClassrooms, which RubidServer runs
// every store.identity_refresh_seconds: it compares the store's enrolment
// versions (bumped in the same transaction as every enrolment change) with
// the last ones seen and rebuilds the cached classrooms whose version moved. Rebuilds are
// serialised (rebuild_mu_) so an older snapshot never replaces a newer one.
//
// Limits (server/limits.h) come first in every call, before the face models
// are asked for: CheckRequestLimits on the whole request (ids kMaxIdBytes,
// names kMaxNameBytes, at most kMaxEnrollImages images), INVALID_ARGUMENT
// naming the field; ListPeople answers at most kMaxListedPeople people
// (RESOURCE_EXHAUSTED). Images are decoded with their EXIF orientation
// applied (server/image_decode.h); the orientation used is returned in
// FrameAnalysis.exif_orientation and Person.exif_orientations. Client
// values in log lines go through LogSafe.
//
// Without a pipeline (faces disabled, or weights missing under
// faces.enabled: auto) the face calls answer FAILED_PRECONDITION with
// unavailable_reason. Names never appear in logs. Thread-safe.
#ifndef RUBI_SERVER_FACE_ENGINE_H_
#define RUBI_SERVER_FACE_ENGINE_H_

#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/functional/any_invocable.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "models/faces/pipeline.h"
#include "models/faces/tracker.h"
#include "rubi/v1/people.pb.h"
#include "rubi/v1/perception.pb.h"
#include "server/caller.h"
#include "server/clock.h"
#include "server/frame_call.h"
#include "server/metrics.h"
#include "server/store/store.h"

namespace rubi::server {

struct FaceEngineOptions {
  int64_t max_pixels = 4096 * 4096;
  absl::Duration max_clock_skew = absl::Seconds(300);
  bool store_thumbnails = false;
  // faces.cluster_unknown / faces.unknown_retention_days (face_engine_unknown.cc).
  bool cluster_unknown = false;
  absl::Duration unknown_retention = absl::Hours(24 * 14);
};

// Shared by face_engine.cc and face_engine_unknown.cc.
namespace engine_internal {
// "toddler" | "adult" | "teacher", or INVALID_ARGUMENT naming the value.
absl::StatusOr<std::string> RoleName(v1::Role role);
void ToProto(const PersonRecord& p, v1::Person* out);
}  // namespace engine_internal

// The face tracks of one StreamFrames call (models/faces/tracker.h; docs/faces.md "Tracks"): one
// FaceTracker per camera id. A stream that switches camera ids mid-way keeps each camera's tracks
// apart (a new camera id starts new tracks; the old camera's tracks end after the lost timeout or
// when it comes back after that). At most kMaxTrackedCameras cameras per stream: naming another
// ends the tracks of the camera seen least recently. Used by one frame at a time (a stream
// analyses its frames one by one).
class StreamTracks {
 public:
  static constexpr int kMaxTrackedCameras = 8;
  explicit StreamTracks(faces::TrackerOptions options = {}) : options_(options) {}
  faces::FaceTracker* ForCamera(const std::string& camera_id, absl::Time capture_time);
  int cameras() const { return static_cast<int>(cameras_.size()); }

 private:
  struct Camera {
    std::unique_ptr<faces::FaceTracker> tracker;
    int64_t used = 0;  // order of last use
  };
  faces::TrackerOptions options_;
  std::map<std::string, Camera> cameras_;
  int64_t uses_ = 0;
};

// A frame may be written only by a robot in the caller's scope, into one of
// its classrooms (server/caller.h).
absl::Status CheckFrameScope(const Caller& caller, const v1::Frame& frame);

class FaceEngine {
 public:
  // `pipeline` may be null; then `unavailable_reason` explains why.
  FaceEngine(std::unique_ptr<faces::FacePipeline> pipeline, std::string unavailable_reason,
             Store* store, Metrics* metrics, const Clock* clock, FaceEngineOptions options);

  bool available() const { return pipeline_ != nullptr; }
  // OK, or FAILED_PRECONDITION with the reason.
  absl::Status Available() const;

  // Analyses `frame` on the calling thread, then calls `done` once its
  // sightings are committed (on the store's committer thread; at once, on
  // this thread, when the frame fails or has no face). `out` must stay alive
  // until then; `frame` only during the call. On error `out` may be partial.
  // `call` says whether the caller still wants the answer: checked before
  // the analysis, before the store and by the sighting writer right before
  // the transaction (server/frame_call.h); a frame no longer wanted ends
  // CANCELLED or DEADLINE_EXCEEDED and stores nothing.
  using FrameDone = absl::AnyInvocable<void(absl::Status) &&>;
  // `tracks` (StreamFrames; null for AnalyzeFrame) links the frame's faces to
  // the stream's tracks: FaceAnalysis.track_id, the identity decided per
  // track, the descriptor skipped for confident tracks, and the stored
  // sightings of a track relabelled when its decision settles or changes.
  void AnalyzeFrameAsync(const v1::Frame& frame, v1::FrameAnalysis* out, FrameDone done,
                         FrameCall call = {}, StreamTracks* tracks = nullptr);
  // The same, waiting for the commit (tests, tools).
  absl::Status AnalyzeFrame(const v1::Frame& frame, v1::FrameAnalysis* out);

  absl::Status EnrollPerson(const Caller& caller, const v1::EnrollPersonRequest& request,
                            v1::Person* out);
  absl::Status AddImages(const Caller& caller, const v1::AddImagesRequest& request,
                         v1::Person* out);
  absl::Status ListPeople(const Caller& caller, const v1::ListPeopleRequest& request,
                          v1::ListPeopleResponse* out);
  absl::Status DeletePerson(const Caller& caller, const v1::DeletePersonRequest& request,
                            v1::DeletePersonResponse* out);
  absl::Status Relabel(const Caller& caller, const v1::RelabelRequest& request,
                       v1::RelabelResponse* out);
  // Semi-supervised naming of unknown faces (face_engine_unknown.cc): cluster the stored
  // unknown descriptors (models/faces/unknown_clusters.h); label a cluster's sightings.
  absl::Status ListUnknownClusters(const Caller& caller,
                                   const v1::ListUnknownClustersRequest& request,
                                   v1::ListUnknownClustersResponse* out);
  absl::Status LabelCluster(const Caller& caller, const v1::LabelClusterRequest& request,
                            v1::LabelClusterResponse* out);

  // Rebuilds the cached classifiers of classrooms whose enrolment version
  // changed in the store since the last call; returns how many. Store errors
  // are logged and retried on the next call.
  int RefreshChangedClassrooms() ABSL_LOCKS_EXCLUDED(mu_);

  // The classroom's current snapshot; null when nobody is enrolled there.
  std::shared_ptr<const faces::IdentityClassifier> Classifier(const std::string& classroom);

 private:
  // Everything up to the store: fills `out` and the sightings to write.
  absl::Status DoAnalyze(const v1::Frame& frame, v1::FrameAnalysis* out,
                         std::vector<SightingRecord>* sightings, StreamTracks* tracks);
  // People.Relabel with a track_id.
  absl::Status RelabelTrack(const Caller& caller, const v1::RelabelRequest& request,
                            v1::RelabelResponse* out);
  // A teacher's track relabel, applied to the live track by the stream that has it.
  void PinTrack(int64_t track_id, std::optional<int64_t> person) ABSL_LOCKS_EXCLUDED(mu_);
  std::optional<std::optional<int64_t>> PinnedTrack(int64_t track_id) ABSL_LOCKS_EXCLUDED(mu_);
  // `orientations`: the EXIF orientation applied to each image, in order.
  absl::StatusOr<std::vector<std::vector<float>>> EnrollmentFeatures(
      const google::protobuf::RepeatedPtrField<v1::EnrollmentImage>& images,
      std::vector<uint32_t>* orientations);
  // Reloads the classroom's features and retrains its classifier.
  void Rebuild(const std::string& classroom) ABSL_LOCKS_EXCLUDED(mu_);
  // `*version`: the classroom's enrolment version the features were read
  // at (unchanged when it cannot be read).
  std::shared_ptr<const faces::IdentityClassifier> Train(const std::string& classroom,
                                                         int64_t* version)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(rebuild_mu_);
  void UpdatePeopleGauge();
  // FAILED_PRECONDITION naming faces.cluster_unknown when it is off.
  absl::Status UnknownClusteringOn() const;
  std::string PipelineName() const;

  std::unique_ptr<faces::FacePipeline> pipeline_;
  std::string unavailable_reason_;
  Store* store_;
  Metrics* metrics_;
  const Clock* clock_;
  FaceEngineOptions options_;

  absl::Mutex rebuild_mu_ ABSL_ACQUIRED_BEFORE(mu_);
  absl::Mutex mu_;
  absl::flat_hash_map<std::string, std::shared_ptr<const faces::IdentityClassifier>> classifiers_
      ABSL_GUARDED_BY(mu_);
  std::map<std::string, int64_t> enrolment_versions_ ABSL_GUARDED_BY(mu_);
  // Tracks relabelled through People.Relabel (at most kMaxPinnedTracks, the oldest forgotten).
  static constexpr size_t kMaxPinnedTracks = 4096;
  absl::flat_hash_map<int64_t, std::optional<int64_t>> pinned_tracks_ ABSL_GUARDED_BY(mu_);
  std::deque<int64_t> pinned_order_ ABSL_GUARDED_BY(mu_);
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_FACE_ENGINE_H_
