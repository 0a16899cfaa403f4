// Expression timeline (dissertation figure 3.7): one channel over the course
// of an activity, every trial aligned at its start, averaged across trials.
//
// Contract:
// - Trials are the ended activities with the given name that CountsInRange;
//   a trial's samples are its sightings in the range (all cameras, known and
//   unknown faces) as (seconds since the trial's start, channel value). The
//   store produces them with one query joining sightings to activities.
// - Bin i covers offsets [i w, (i + 1) w). Bins run to the end of the longest
//   trial (or its last sample, if later); at least one bin; more than
//   kMaxTimelineBins is INVALID_ARGUMENT. Negative offsets are ignored.
// - Per bin: each trial with samples there contributes the mean of its
//   samples (so a trial seen by three cameras is not counted three times);
//   mean and sample std (n - 1; 0 for one trial) are across those trials.
//   trials_running counts trials whose duration reaches the bin's start
//   (bin 0: every trial); a bin nobody saw has trials = 0, mean = std = 0.
// - INVALID_ARGUMENT: bin width not finite or <= 0, empty activity name.
//   NOT_FOUND: no trial of that name in the range.
#ifndef RUBI_MODELS_ANALYTICS_TIMELINE_H_
#define RUBI_MODELS_ANALYTICS_TIMELINE_H_

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "models/analytics/records.h"

namespace rubi::analytics {

inline constexpr size_t kMaxTimelineBins = 10000;

struct TimelineTrial {
  std::string activity_id;
  double seconds = 0.0;  // full duration (not clipped: alignment is to the start)
  std::vector<std::pair<double, float>> samples;  // (offset seconds, value)
};

absl::StatusOr<std::vector<TimelineTrial>> CollectTimelineTrials(
    std::span<const Activity> activities, std::span<const Sighting> sightings,
    const TimeRange& range, std::string_view activity_name, Channel channel);

struct TimelineBin {
  double start_offset_seconds = 0.0;
  double mean = 0.0;
  double std = 0.0;
  uint32_t trials = 0;
  uint32_t trials_running = 0;
  uint64_t sightings = 0;
};

struct Timeline {
  double bin_width_seconds = 0.0;
  uint32_t trials = 0;
  std::vector<TimelineBin> bins;
};

absl::StatusOr<Timeline> ComputeTimeline(std::span<const TimelineTrial> trials,
                                         double bin_width_seconds);

}  // namespace rubi::analytics

#endif  // RUBI_MODELS_ANALYTICS_TIMELINE_H_
