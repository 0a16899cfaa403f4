// RUBIGram (dissertation sections 2.5 and 3.5.3): who is seen with RUBI, and
// with whom, over activity intervals.
//
// Definitions (docs/analytics.md). The intervals are the non-idle ended
// activities overlapping the time range; interval i has weight w_i = 1
// (kIntervals) or its clipped duration in seconds (kSeconds); W = sum w_i.
// S_i = the known people seen in interval i (unknown faces excluded).
//   P(x)    = sum_{i : x in S_i} w_i / W
//   P(x, y) = sum_{i : x, y in S_i} w_i / W
//   chance_corrected(x, y) = P(x, y) - P(x) P(y)
// Nodes are the people seen in at least max(1, min_support) intervals; the
// intervals of dropped people still count in W. Every pair of nodes gets an
// edge, including pairs never seen together. W = 0 (no intervals, or only
// zero-length ones under kSeconds) gives no nodes and no edges.
//
// Performance: the core takes a PresenceTable - one bitset of people per
// interval, which rubid fills from its per-(activity, person) aggregate
// (Store::Presence, server/store/store.h; equal to SELECT activity_id, person_id FROM
// sightings ... GROUP BY 1, 2) - so the work is O(intervals x people seen
// per interval ^ 2), independent of the number of sightings.
#ifndef RUBI_MODELS_ANALYTICS_RUBIGRAM_H_
#define RUBI_MODELS_ANALYTICS_RUBIGRAM_H_

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "models/analytics/records.h"

namespace rubi::analytics {

enum class Weighting { kIntervals, kSeconds };

// People x intervals presence. People are dense indices into person_ids().
class PresenceTable {
 public:
  // person_ids must be distinct and non-empty (INVALID_ARGUMENT otherwise).
  static absl::StatusOr<PresenceTable> Create(std::vector<std::string> person_ids);

  // Appends an interval of `seconds` (finite, >= 0) with nobody seen yet;
  // returns its row.
  absl::StatusOr<size_t> AddInterval(double seconds);
  // INVALID_ARGUMENT for a row or person out of range. Idempotent.
  absl::Status MarkSeen(size_t row, size_t person);

  size_t num_people() const { return person_ids_.size(); }
  size_t num_intervals() const { return seconds_.size(); }
  const std::vector<std::string>& person_ids() const { return person_ids_; }
  double seconds(size_t row) const { return seconds_[row]; }
  bool Seen(size_t row, size_t person) const {
    return (bits_[row * words_ + person / 64] >> (person % 64)) & 1u;
  }
  std::span<const uint64_t> Row(size_t row) const { return {&bits_[row * words_], words_}; }

 private:
  explicit PresenceTable(std::vector<std::string> person_ids);

  std::vector<std::string> person_ids_;
  size_t words_;
  std::vector<double> seconds_;
  std::vector<uint64_t> bits_;  // num_intervals x words_
};

// The records path: intervals = activities that CountsInRange and are not
// idle (unless include_idle); a sighting marks its person present in its
// activity when it is known, its activity_id is one of those intervals and
// its time is in the range. People are sorted by id. Sightings of other
// activities are ignored.
absl::StatusOr<PresenceTable> BuildPresenceTable(std::span<const Activity> activities,
                                                 std::span<const Sighting> sightings,
                                                 const TimeRange& range, bool include_idle = false);

struct RubiGramOptions {
  Weighting weighting = Weighting::kIntervals;
  uint32_t min_support = 0;
};

struct RubiGramNode {
  std::string person_id;
  double p = 0.0;
  uint32_t intervals = 0;
  double seconds_with_rubi = 0.0;
};

struct RubiGramEdge {
  size_t a = 0, b = 0;  // indices into RubiGram::nodes, a < b
  double p_joint = 0.0;
  double chance_corrected = 0.0;
  uint32_t intervals_together = 0;
  double seconds_together = 0.0;
};

struct RubiGram {
  Weighting weighting = Weighting::kIntervals;
  uint32_t total_intervals = 0;
  double total_seconds = 0.0;
  std::vector<RubiGramNode> nodes;  // in PresenceTable person order
  std::vector<RubiGramEdge> edges;  // (a, b) in lexicographic order
};

RubiGram ComputeRubiGram(const PresenceTable& table, const RubiGramOptions& options);

}  // namespace rubi::analytics

#endif  // RUBI_MODELS_ANALYTICS_RUBIGRAM_H_
