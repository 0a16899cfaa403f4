#include "models/faces/tracker.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <random>
#include <tuple>

namespace rubi::faces {
namespace {

float Iou(const cv::Rect2f& a, const cv::Rect2f& b) {
  const float inter = (a & b).area();
  const float uni = a.area() + b.area() - inter;
  return uni > 0 ? inter / uni : 0.0f;
}

// Mean distance between two landmark sets, each in units of its own box (0 when either is
// missing: the box decides alone).
float ShapeDistance(const std::vector<cv::Point2f>& a, const cv::Rect2f& box_a,
                    const std::vector<cv::Point2f>& b, const cv::Rect2f& box_b) {
  if (a.empty() || a.size() != b.size() || box_a.area() <= 0 || box_b.area() <= 0) return 0.0f;
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double ax = (a[i].x - box_a.x) / box_a.width, ay = (a[i].y - box_a.y) / box_a.height;
    const double bx = (b[i].x - box_b.x) / box_b.width, by = (b[i].y - box_b.y) / box_b.height;
    sum += std::hypot(ax - bx, ay - by);
  }
  return static_cast<float>(sum / a.size());
}

cv::Point2f Centre(const cv::Rect2f& r) { return {r.x + r.width / 2, r.y + r.height / 2}; }

}  // namespace

uint64_t NewTrackId() {
  static std::mutex mu;
  static std::mt19937_64 rng(std::random_device{}());
  std::lock_guard<std::mutex> lock(mu);
  uint64_t id = 0;
  while (id == 0) id = rng() >> 2;
  return id;
}

FaceTracker::FaceTracker(TrackerOptions options, std::function<uint64_t()> new_id)
    : options_(options), new_id_(std::move(new_id)) {}

cv::Rect2f FaceTracker::Predict(const Track& t, absl::Time time) const {
  const float dt = static_cast<float>(absl::ToDoubleSeconds(time - t.last_seen));
  cv::Rect2f r = t.box;
  r.x += t.velocity.x * dt;
  r.y += t.velocity.y * dt;
  return r;
}

void FaceTracker::Leader(const Track& t, std::string* label, double* lead, double* second,
                         double* total) {
  *lead = -1, *second = 0, *total = 0;
  for (const auto& [l, e] : t.evidence) {
    *total += e;
    if (e > *lead) {
      *second = std::max(*second, *lead);
      *lead = e;
      *label = l;
    } else {
      *second = std::max(*second, e);
    }
  }
  if (*lead < 0) *lead = 0;
}

bool FaceTracker::Confident(const Track& t) const {
  if (t.pinned) return true;
  if (t.evidence_frames < options_.min_frames_confident) return false;
  std::string label;
  double lead, second, total;
  Leader(t, &label, &lead, &second, &total);
  return lead - second >= options_.confident_margin;
}

std::vector<FaceTracker::Assignment> FaceTracker::Associate(
    absl::Time time, const std::vector<AnalyzedFace>& faces) {
  std::vector<Assignment> out(faces.size());
  frame_tracks_.assign(faces.size(), std::numeric_limits<size_t>::max());
  if (last_time_ && time < *last_time_) {
    last_frame_tracked_ = false;
    return out;  // out of time order: not tracked, state untouched
  }
  last_frame_tracked_ = true;
  last_time_ = time;
  // Tracks lost for longer than the timeout end.
  std::erase_if(tracks_,
                [&](const Track& t) { return time - t.last_seen > options_.lost_timeout; });

  struct Pair {
    float score, iou;
    size_t track, face;
  };
  std::vector<Pair> pairs;
  for (size_t ti = 0; ti < tracks_.size(); ++ti) {
    const cv::Rect2f predicted = Predict(tracks_[ti], time);
    for (size_t fi = 0; fi < faces.size(); ++fi) {
      const cv::Rect2f& box = faces[fi].detection.box;
      const float iou = Iou(predicted, box);
      if (iou < options_.min_iou) continue;
      const float shape =
          ShapeDistance(tracks_[ti].landmarks, tracks_[ti].box, faces[fi].landmarks, box);
      pairs.push_back({iou - options_.shape_weight * shape, iou, ti, fi});
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) {
    return std::tie(b.score, a.track, a.face) < std::tie(a.score, b.track, b.face);
  });
  std::vector<bool> track_used(tracks_.size(), false), face_used(faces.size(), false);
  for (const Pair& p : pairs) {
    if (track_used[p.track] || face_used[p.face]) continue;
    track_used[p.track] = face_used[p.face] = true;
    Track& t = tracks_[p.track];
    const float dt = static_cast<float>(absl::ToDoubleSeconds(time - t.last_seen));
    const cv::Rect2f& box = faces[p.face].detection.box;
    if (dt > 0) t.velocity = (Centre(box) - Centre(t.box)) * (1.0f / dt);
    t.box = box;
    t.landmarks = faces[p.face].landmarks;
    t.last_seen = time;
    t.matched_iou = p.iou;
    ++t.frames;
    frame_tracks_[p.face] = p.track;
    out[p.face].track_id = t.id;
    out[p.face].skip_identity = Confident(t) && p.iou >= options_.skip_min_iou &&
                                (t.pinned || (options_.refresh_every > 0 &&
                                              t.frames_since_feature + 1 < options_.refresh_every));
  }
  // New tracks for the faces left over, making room by ending the longest-unseen tracks.
  for (size_t fi = 0; fi < faces.size(); ++fi) {
    if (face_used[fi]) continue;
    Track t;
    t.id = new_id_();
    t.box = faces[fi].detection.box;
    t.landmarks = faces[fi].landmarks;
    t.last_seen = time;
    t.frames = 1;
    t.matched_iou = 1.0f;
    tracks_.push_back(std::move(t));
    frame_tracks_[fi] = tracks_.size() - 1;
    out[fi].track_id = tracks_.back().id;
    out[fi].new_track = true;
  }
  while (static_cast<int>(tracks_.size()) > options_.max_tracks) {
    // The longest-unseen track not in this frame (this frame's faces are at most max_faces).
    size_t oldest = tracks_.size();
    for (size_t i = 0; i < tracks_.size(); ++i) {
      if (tracks_[i].last_seen == time) continue;
      if (oldest == tracks_.size() || tracks_[i].last_seen < tracks_[oldest].last_seen) oldest = i;
    }
    if (oldest == tracks_.size()) break;
    tracks_.erase(tracks_.begin() + static_cast<std::ptrdiff_t>(oldest));
    for (size_t& idx : frame_tracks_) {
      if (idx != std::numeric_limits<size_t>::max() && idx > oldest) --idx;
    }
  }
  return out;
}

std::vector<FaceTracker::Decision> FaceTracker::Observe(const std::vector<Assignment>& assignments,
                                                        const std::vector<AnalyzedFace>& faces) {
  std::vector<Decision> out(faces.size());
  for (size_t fi = 0; fi < faces.size(); ++fi) {
    Decision& d = out[fi];
    const bool tracked = last_frame_tracked_ && fi < assignments.size() &&
                         assignments[fi].track_id != 0 && fi < frame_tracks_.size() &&
                         frame_tracks_[fi] < tracks_.size() &&
                         tracks_[frame_tracks_[fi]].id == assignments[fi].track_id;
    if (!tracked) {
      d.identity = faces[fi].identity;
      d.frames = 1;
      continue;
    }
    Track& t = tracks_[frame_tracks_[fi]];
    d.track_id = t.id;
    d.frames = t.frames;
    if (faces[fi].identity) {
      const IdentityResult& r = *faces[fi].identity;
      t.frames_since_feature = 0;
      t.last_result = r;
      if (!t.pinned) {
        t.evidence[r.known ? r.person_id : std::string()] += std::max(0.0f, r.confidence);
        ++t.evidence_frames;
      }
    } else if (assignments[fi].skip_identity) {
      ++t.frames_since_feature;
    }
    if (t.evidence.empty()) continue;  // no classifier: nothing to decide
    std::string label;
    double lead, second, total;
    Leader(t, &label, &lead, &second, &total);
    IdentityResult id = t.last_result;
    id.known = !label.empty();
    id.person_id = label;
    id.confidence = total > 0 ? static_cast<float>(lead / total) : 0.0f;
    d.identity = id;
    d.confident = Confident(t);
    if (d.confident && (!t.settled || *t.settled != label)) {
      d.relabel_track = true;
      t.settled = label;
    }
  }
  return out;
}

bool FaceTracker::Pin(uint64_t track_id, const std::string& person_id) {
  for (Track& t : tracks_) {
    if (t.id != track_id) continue;
    t.pinned = true;
    t.evidence.clear();
    t.evidence[person_id] = 1.0;
    t.settled = person_id;
    t.last_result.known = !person_id.empty();
    t.last_result.person_id = person_id;
    return true;
  }
  return false;
}

}  // namespace rubi::faces
