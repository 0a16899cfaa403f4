// FaceTracker: links the faces of one camera's successive frames into tracks, and decides a
// track's identity from the evidence of all its frames (docs/faces.md, "Tracks"). No gRPC, no
// storage: the server keeps one tracker per (stream, camera) and writes the decisions.
//
// Per frame, in two steps around the pipeline's identity stage (pipeline.h, AnalyzeOptions):
//
//   Associate(time, faces)  after detection and landmarks. Each live track predicts its box at
//     `time` (constant velocity from its last two matches); a (track, face) pair is a candidate
//     when the IoU of the predicted box and the face's box is >= min_iou; its score is that IoU
//     minus shape_weight x the mean distance between the two 68-point landmark sets, each
//     normalised to its own box (so two faces crossing are told apart by pose and shape, not
//     only by overlap). Candidates are taken greedily, best score first, one face per track.
//     A face left over starts a new track with a fresh random 62-bit id. A track not matched
//     for more than lost_timeout of capture time ends (the face left the view); a face that
//     comes back after that gets a new track. Returns, per face, its track and whether its
//     identity feature may be skipped: only for a confident track, matched with IoU >=
//     skip_min_iou, whose last feature is fewer than refresh_every frames old.
//   Observe(assignments, faces)  after the identity stage. A face with an identity adds its
//     confidence to its track's evidence for that label (a person id, or "" = unknown). The
//     track's label is the label with the most evidence; it is confident once it has at least
//     min_frames_confident frames of evidence and leads the runner-up by confident_margin.
//     Every face of the track reports the track's label (confidence = the label's share of the
//     evidence), not its own frame's guess.
//
// How a label changes: while a track is not confident, each frame reports the current leader,
// which may differ from frame to frame. The first time the track is confident, and whenever a
// confident track's leader changes later (the periodic refresh adds evidence), the decision says
// `relabel_track`: the caller relabels every stored frame of the track to the decided label.
//
// Frames out of time order (capture time before the tracker's last frame) are not tracked: every
// face gets track 0 ("no track"), its own identity, and the tracker state is left untouched.
// Not thread-safe: one tracker per camera of a stream, used by one frame at a time.
#ifndef RUBI_MODELS_FACES_TRACKER_H_
#define RUBI_MODELS_FACES_TRACKER_H_

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "models/faces/pipeline.h"

namespace rubi::faces {

struct TrackerOptions {
  absl::Duration lost_timeout = absl::Seconds(1);
  float min_iou = 0.2f;
  float shape_weight = 1.0f;
  float skip_min_iou = 0.5f;
  int min_frames_confident = 3;
  double confident_margin = 1.5;
  // A confident track recomputes its feature every refresh_every-th frame (0: never skipped).
  int refresh_every = 8;
  // Live tracks at most; beyond it the longest-unseen track ends.
  int max_tracks = 64;
};

// A fresh random track id in [1, 2^62).
uint64_t NewTrackId();

class FaceTracker {
 public:
  struct Assignment {
    uint64_t track_id = 0;  // 0: not tracked (frame out of time order)
    bool new_track = false;
    bool skip_identity = false;
  };
  struct Decision {
    uint64_t track_id = 0;
    // The track's label (or, untracked, the face's own result); unset when the face has no
    // identity and the track no evidence (no classifier).
    std::optional<IdentityResult> identity;
    bool confident = false;
    // Relabel every stored frame of the track to `identity` (see the header comment).
    bool relabel_track = false;
    int frames = 0;  // frames of the track so far, this one included
  };

  explicit FaceTracker(TrackerOptions options = {}, std::function<uint64_t()> new_id = NewTrackId);

  std::vector<Assignment> Associate(absl::Time time, const std::vector<AnalyzedFace>& faces);
  // `faces` as returned by the pipeline for the same frame, in the same order.
  std::vector<Decision> Observe(const std::vector<Assignment>& assignments,
                                const std::vector<AnalyzedFace>& faces);

  int live_tracks() const { return static_cast<int>(tracks_.size()); }
  std::optional<absl::Time> last_time() const { return last_time_; }
  const TrackerOptions& options() const { return options_; }

  // Pins a track's label (a teacher's relabel): its evidence is replaced by the label and no
  // later refresh changes it. Unknown (or ended) tracks are ignored; returns whether it was live.
  bool Pin(uint64_t track_id, const std::string& person_id);

 private:
  struct Track {
    uint64_t id = 0;
    cv::Rect2f box;
    std::vector<cv::Point2f> landmarks;
    absl::Time last_seen;
    cv::Point2f velocity{0, 0};  // box centre, pixels per second
    std::map<std::string, double> evidence;
    int evidence_frames = 0;
    int frames = 0;
    int frames_since_feature = 0;
    bool pinned = false;
    std::optional<std::string> settled;  // the label the stored frames were last set to
    IdentityResult last_result;          // distance / threshold of the last computed feature
    float matched_iou = 0.0f;            // this frame's association
  };
  cv::Rect2f Predict(const Track& t, absl::Time time) const;
  // The leading label, its evidence and the runner-up's.
  static void Leader(const Track& t, std::string* label, double* lead, double* second,
                     double* total);
  bool Confident(const Track& t) const;

  TrackerOptions options_;
  std::function<uint64_t()> new_id_;
  std::vector<Track> tracks_;
  std::optional<absl::Time> last_time_;
  bool last_frame_tracked_ = true;
  std::vector<size_t> frame_tracks_;  // per face of the last Associate: index into tracks_
};

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_TRACKER_H_
