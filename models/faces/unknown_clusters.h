// Constrained agglomerative clustering of unknown faces' identity descriptors
// (dissertation 7.2.1: learn faces with little labelling - cluster the faces
// nobody enrolled, let the teacher name a cluster).
//
// Contract:
//   - Average linkage (UPGMA) on the Euclidean distance between descriptors,
//     the distance the deep recogniser uses (pipeline.h, IdentityPipeline::
//     kDeep). Clusters merge, closest pair first, until the closest pair is
//     farther apart than `threshold` (a pair at exactly `threshold` merges).
//   - Cannot-link: faces with the same `group` value (the frame they were
//     seen in: two faces of one frame are two different people) never end up
//     in one cluster. A cluster holding a face of group g is never merged with
//     another cluster holding a face of group g.
//   - Deterministic: ties are broken by the lowest face index; the result
//     does not depend on anything but the input order.
//   - Output: every face in exactly one cluster; members ascending; clusters
//     ordered by their first (lowest) member index.
//   - Cost: nearest-neighbour chain, O(n^2) time and n(n-1)/2 floats of
//     memory (about 50 MB at kMaxUnknownClusterFaces). More faces than that
//     is INVALID_ARGUMENT: the caller clusters the most recent ones.
//     Average linkage with the cannot-link rule (a forbidden pair is at
//     infinity, and stays there after merges) is still "reducible", so the
//     chain finds the same merges as the greedy closest-pair-first loop.
// Why not a library: no Debian library does agglomerative clustering with
// cannot-link constraints - OpenCV has kmeans and partition (no
// constraints), dlib's chinese_whispers has none either.
#ifndef RUBI_MODELS_FACES_UNKNOWN_CLUSTERS_H_
#define RUBI_MODELS_FACES_UNKNOWN_CLUSTERS_H_

#include <cstdint>
#include <span>
#include <vector>

#include "absl/status/statusor.h"
#include "models/faces/identity.h"

namespace rubi::faces {

inline constexpr int kMaxUnknownClusterFaces = 5000;
// Derived from the deep recogniser's fallback open-set threshold,
// kDeepFallbackThreshold = 0.6 (dlib's pairwise "same person" distance; the
// calibrated per-classroom threshold is a distance to a person's mean, not
// between two faces, so it is not what average linkage compares), lowered by
// 0.1 because a mixed cluster makes the teacher mislabel a child while a split
// one only costs another click: on ORL (30 people) 0.6 fuses two pairs of
// people (purity 0.933) and 0.5 fuses none (purity 1.000, completeness 0.973;
// docs/faces.md "Naming unknown faces").
inline constexpr float kDefaultUnknownClusterThreshold = kDeepFallbackThreshold - 0.1f;

struct UnknownClusterOptions {
  float threshold = kDefaultUnknownClusterThreshold;
};

// `descriptors` all of one length; `groups` empty (no constraint) or one per
// descriptor. INVALID_ARGUMENT for more than kMaxUnknownClusterFaces faces,
// mismatched lengths, a NaN/negative threshold or a groups size mismatch.
absl::StatusOr<std::vector<std::vector<int>>> ClusterUnknownFaces(
    std::span<const std::vector<float>> descriptors, std::span<const int64_t> groups,
    const UnknownClusterOptions& options = {});

// How well `clusters` recover `labels` (one label per face): purity = share
// of faces whose cluster's majority label is their own; completeness = share
// of faces that sit in the cluster holding the largest part of their label.
struct ClusterQuality {
  double purity = 0.0;
  double completeness = 0.0;
};
ClusterQuality MeasureClusters(const std::vector<std::vector<int>>& clusters,
                               const std::vector<int>& labels);

}  // namespace rubi::faces

#endif  // RUBI_MODELS_FACES_UNKNOWN_CLUSTERS_H_
