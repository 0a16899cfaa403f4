// Activity preference (dissertation section 2.5, table 2.1): how often faces
// showed an expression during each activity, and how that agrees with the
// judges' rankings of the activities.
//
// Contract:
// - Core input is one TrialCounts per ended activity trial, which the store
//   produces with one GROUP BY activity_id query (COUNT(*) and
//   SUM(channel > ?threshold) per channel); CountTrials computes the same
//   from in-memory records. Every face counts, known or unknown.
// - A face counts for a channel when its value is strictly greater than the
//   threshold; thresholds must be in (0, 1) (INVALID_ARGUMENT otherwise).
// - Per activity name (trials pooled): raw_count = sum of counts;
//   normalized_count = raw_count / faces_seen (0 without faces);
//   per_minute = raw_count / (activity_seconds / 60) (0 for zero duration).
//   Ranks are fractional, 1 = lowest score ("liked least"), ties averaged.
//   Idle activities are not preferences (CountTrials skips them).
// - CompareWithRatings: all judges rank the same set of >= 3 activity names
//   (INVALID_ARGUMENT: no judges, duplicate judge, fewer than 3, a different
//   count or a different name than judge 0, a rank not finite or outside
//   [1, n], a duplicate name within a judge, all ranks equal); a ranked name
//   with no trial is NOT_FOUND; FAILED_PRECONDITION when no ranked activity
//   has any face. Ties are allowed and become average ranks before anything
//   else ({1, 1, 3} == {1.5, 1.5, 3}). For every channel, Pearson r (two-
//   tailed p, n - 2 df) of the chosen score against each judge and against
//   the per-activity mean of the judges' ranks; the judges' agreement is r
//   for every pair of judges and its mean. A channel whose score is constant
//   has defined = false (r = 0, p = 1) - not an error.
#ifndef RUBI_MODELS_ANALYTICS_PREFERENCES_H_
#define RUBI_MODELS_ANALYTICS_PREFERENCES_H_

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "models/analytics/records.h"
#include "models/analytics/stats.h"

namespace rubi::analytics {

inline constexpr double kDefaultThreshold = 0.95;

absl::Status ValidateThreshold(double threshold);

struct TrialCounts {
  std::string activity_id;
  std::string name;
  ActivityKind kind = ActivityKind::kGame;
  double seconds = 0.0;                        // clipped to the range
  uint64_t faces = 0;                          // sightings in the trial and the range
  std::array<uint64_t, kNumChannels> above{};  // sightings with channel > threshold
};

// One entry per activity that CountsInRange and is not idle, in input order;
// sightings count when their activity_id matches and their time is in range.
absl::StatusOr<std::vector<TrialCounts>> CountTrials(std::span<const Activity> activities,
                                                     std::span<const Sighting> sightings,
                                                     const TimeRange& range, double threshold);

struct ActivityPreference {
  std::string name;
  ActivityKind kind = ActivityKind::kGame;  // of the first trial
  uint32_t trials = 0;
  double activity_seconds = 0.0;
  uint64_t faces_seen = 0;
  uint64_t raw_count = 0;
  double normalized_count = 0.0;
  double per_minute = 0.0;
  double rank_normalized = 0.0;
  double rank_raw = 0.0;
};

// Sorted by normalized_count descending, then name. Empty input -> empty.
std::vector<ActivityPreference> ComputePreferences(std::span<const TrialCounts> trials,
                                                   Channel channel);

enum class Score { kRawCount, kNormalized, kPerMinute };

struct JudgeRanking {
  std::string judge;
  std::vector<std::pair<std::string, double>> ranks;  // activity name -> rank
};

struct ChannelAgreement {
  Channel channel = Channel::kJoy;
  Correlation vs_mean;
  std::vector<Correlation> per_judge;  // judge order
  double mean_r_over_judges = 0.0;     // over defined per_judge; 0 if none
  std::vector<double> scores;          // activities order
};

struct JudgePair {
  size_t a = 0, b = 0;  // judge indices, a < b
  Correlation correlation;
};

struct RatingsComparison {
  Score score = Score::kRawCount;
  std::vector<std::string> judges;
  std::vector<std::string> activities;           // sorted by name
  std::vector<std::vector<double>> judge_ranks;  // [judge][activity], ties averaged
  std::vector<double> mean_ranks;                // [activity]
  std::vector<ChannelAgreement> channels;        // kAllChannels order
  std::vector<JudgePair> judge_pairs;            // empty with one judge
  double mean_pairwise_judge_r = 0.0;
  std::vector<std::string> unrated_activities;  // sorted
};

absl::StatusOr<RatingsComparison> CompareWithRatings(std::span<const TrialCounts> trials,
                                                     std::span<const JudgeRanking> judges,
                                                     Score score);

}  // namespace rubi::analytics

#endif  // RUBI_MODELS_ANALYTICS_PREFERENCES_H_
