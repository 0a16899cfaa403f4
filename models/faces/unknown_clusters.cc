#include "models/faces/unknown_clusters.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "absl/strings/str_format.h"

namespace rubi::faces {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// The strict upper triangle of a symmetric n x n matrix, row by row.
class Condensed {
 public:
  explicit Condensed(size_t n) : n_(n), d_(n * (n - 1) / 2) {}
  float& at(size_t i, size_t j) {
    if (i > j) std::swap(i, j);
    return d_[i * n_ - i * (i + 1) / 2 + (j - i - 1)];
  }

 private:
  size_t n_;
  std::vector<float> d_;
};

}  // namespace

absl::StatusOr<std::vector<std::vector<int>>> ClusterUnknownFaces(
    std::span<const std::vector<float>> descriptors, std::span<const int64_t> groups,
    const UnknownClusterOptions& options) {
  const size_t n = descriptors.size();
  if (n > static_cast<size_t>(kMaxUnknownClusterFaces)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%d faces to cluster; the limit is %d (cluster the most recent ones)", n,
                        kMaxUnknownClusterFaces));
  }
  if (!groups.empty() && groups.size() != n) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%d groups for %d faces; give one per face or none", groups.size(), n));
  }
  if (!(options.threshold >= 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("threshold %g must be a non-negative number", options.threshold));
  }
  for (size_t i = 1; i < n; ++i) {
    if (descriptors[i].size() != descriptors[0].size()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("descriptor %d has %d values but descriptor 0 has %d", i,
                          descriptors[i].size(), descriptors[0].size()));
    }
  }
  if (n == 0) return std::vector<std::vector<int>>{};

  Condensed dist(n);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = i + 1; j < n; ++j) {
      if (!groups.empty() && groups[i] == groups[j]) {
        dist.at(i, j) = kInf;
        continue;
      }
      double s = 0;
      for (size_t k = 0; k < descriptors[i].size(); ++k) {
        const double d = static_cast<double>(descriptors[i][k]) - descriptors[j][k];
        s += d * d;
      }
      dist.at(i, j) = static_cast<float>(std::sqrt(s));
    }
  }

  std::vector<std::vector<int>> members(n);
  std::vector<int> size(n, 1);
  for (size_t i = 0; i < n; ++i) members[i] = {static_cast<int>(i)};
  std::vector<int> active(n);  // ascending, so ties go to the lowest index
  for (size_t i = 0; i < n; ++i) active[i] = static_cast<int>(i);
  std::vector<std::vector<int>> done;
  auto deactivate = [&](int c) { active.erase(std::find(active.begin(), active.end(), c)); };

  std::vector<int> chain;
  while (!active.empty()) {
    if (chain.empty()) chain.push_back(active.front());
    const int a = chain.back();
    const int prev = chain.size() >= 2 ? chain[chain.size() - 2] : -1;
    int b = -1;
    float best = kInf;
    for (int c : active) {
      if (c == a) continue;
      const float d = dist.at(a, c);
      if (d < best) {
        best = d;
        b = c;
      }
    }
    // Preferring the chain's previous element on a tie keeps the chain from cycling.
    if (prev >= 0 && b >= 0 && dist.at(a, prev) == best) b = prev;
    if (b < 0 || !(best <= options.threshold)) {
      // Nothing within the threshold now means nothing ever (reducibility).
      done.push_back(std::move(members[a]));
      deactivate(a);
      chain.pop_back();
      continue;
    }
    if (b != prev) {
      chain.push_back(b);
      continue;
    }
    // Reciprocal nearest neighbours within the threshold: merge into the lower index.
    chain.resize(chain.size() - 2);
    const int keep = std::min(a, b), drop = std::max(a, b);
    const double nk = size[keep], nd = size[drop];
    for (int k : active) {
      if (k == keep || k == drop) continue;
      // Lance-Williams update for average linkage; infinity (cannot-link) stays.
      const float dk = dist.at(keep, k), dd = dist.at(drop, k);
      dist.at(keep, k) =
          (dk == kInf || dd == kInf) ? kInf : static_cast<float>((nk * dk + nd * dd) / (nk + nd));
    }
    size[keep] += size[drop];
    members[keep].insert(members[keep].end(), members[drop].begin(), members[drop].end());
    members[drop].clear();
    deactivate(drop);
  }
  for (auto& m : done) std::sort(m.begin(), m.end());
  std::sort(done.begin(), done.end(),
            [](const std::vector<int>& x, const std::vector<int>& y) { return x[0] < y[0]; });
  return done;
}

ClusterQuality MeasureClusters(const std::vector<std::vector<int>>& clusters,
                               const std::vector<int>& labels) {
  ClusterQuality q;
  if (labels.empty()) return q;
  int majority_sum = 0;
  std::map<int, int> best_part;  // label -> its largest count in one cluster
  for (const auto& c : clusters) {
    std::map<int, int> counts;
    for (int i : c) ++counts[labels[static_cast<size_t>(i)]];
    int majority = 0;
    for (const auto& [label, count] : counts) {
      majority = std::max(majority, count);
      best_part[label] = std::max(best_part[label], count);
    }
    majority_sum += majority;
  }
  int complete_sum = 0;
  for (const auto& [label, count] : best_part) complete_sum += count;
  q.purity = static_cast<double>(majority_sum) / labels.size();
  q.completeness = static_cast<double>(complete_sum) / labels.size();
  return q;
}

}  // namespace rubi::faces
