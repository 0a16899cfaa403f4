#include "models/analytics/timeline.h"

#include <algorithm>
#include <cmath>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"

namespace rubi::analytics {

absl::StatusOr<std::vector<TimelineTrial>> CollectTimelineTrials(
    std::span<const Activity> activities, std::span<const Sighting> sightings,
    const TimeRange& range, std::string_view activity_name, Channel channel) {
  if (absl::Status s = ValidateTimeRange(range); !s.ok()) return s;
  if (activity_name.empty()) return absl::InvalidArgumentError("activity name is empty");
  std::vector<TimelineTrial> trials;
  absl::flat_hash_map<std::string_view, std::pair<size_t, absl::Time>> index;
  for (const Activity& a : activities) {
    if (a.name != activity_name || !CountsInRange(a, range)) continue;
    if (!index.emplace(a.id, std::make_pair(trials.size(), a.start)).second) continue;
    trials.push_back({a.id, absl::ToDoubleSeconds(a.end - a.start), {}});
  }
  if (trials.empty()) {
    return absl::NotFoundError(absl::StrCat("activity '", std::string(activity_name),
                                            "' has no ended trial in the time range"));
  }
  for (const Sighting& s : sightings) {
    if (!range.Contains(s.time)) continue;
    auto it = index.find(s.activity_id);
    if (it == index.end()) continue;
    trials[it->second.first].samples.emplace_back(absl::ToDoubleSeconds(s.time - it->second.second),
                                                  s.value(channel));
  }
  return trials;
}

absl::StatusOr<Timeline> ComputeTimeline(std::span<const TimelineTrial> trials,
                                         double bin_width_seconds) {
  if (!std::isfinite(bin_width_seconds) || bin_width_seconds <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("bin_width_seconds must be > 0, got ", bin_width_seconds));
  }
  if (trials.empty()) return absl::NotFoundError("no trials to build a timeline from");
  double longest = 0.0;
  for (const TimelineTrial& t : trials) {
    longest = std::max(longest, t.seconds);
    for (const auto& [offset, value] : t.samples) longest = std::max(longest, offset);
  }
  double num = std::max(1.0, std::ceil(longest / bin_width_seconds));
  // A sample exactly at (or after) a trial's end opens a bin of its own.
  for (const TimelineTrial& t : trials) {
    for (const auto& [offset, value] : t.samples) {
      if (offset >= 0.0) num = std::max(num, std::floor(offset / bin_width_seconds) + 1.0);
    }
  }
  if (num > static_cast<double>(kMaxTimelineBins)) {
    return absl::InvalidArgumentError(
        absl::StrCat("bin_width_seconds ", bin_width_seconds, " gives ", num, " bins over ",
                     longest, " seconds; the limit is ", kMaxTimelineBins, " (use a wider bin)"));
  }
  const size_t num_bins = static_cast<size_t>(num);

  Timeline out;
  out.bin_width_seconds = bin_width_seconds;
  out.trials = static_cast<uint32_t>(trials.size());
  out.bins.resize(num_bins);
  // Welford across trials per bin: numerically safe, one pass.
  std::vector<double> m2(num_bins, 0.0);
  std::vector<double> trial_sum(num_bins);
  std::vector<uint32_t> trial_n(num_bins);
  for (size_t i = 0; i < num_bins; ++i) out.bins[i].start_offset_seconds = i * bin_width_seconds;
  for (const TimelineTrial& t : trials) {
    std::fill(trial_sum.begin(), trial_sum.end(), 0.0);
    std::fill(trial_n.begin(), trial_n.end(), 0u);
    for (const auto& [offset, value] : t.samples) {
      if (offset < 0.0) continue;
      const size_t bin = std::min(num_bins - 1, static_cast<size_t>(offset / bin_width_seconds));
      trial_sum[bin] += value;
      ++trial_n[bin];
    }
    for (size_t i = 0; i < num_bins; ++i) {
      TimelineBin& b = out.bins[i];
      if (i == 0 || t.seconds > b.start_offset_seconds) ++b.trials_running;
      if (trial_n[i] == 0) continue;
      const double x = trial_sum[i] / trial_n[i];
      b.sightings += trial_n[i];
      ++b.trials;
      const double delta = x - b.mean;
      b.mean += delta / b.trials;
      m2[i] += delta * (x - b.mean);
    }
  }
  for (size_t i = 0; i < num_bins; ++i) {
    TimelineBin& b = out.bins[i];
    b.std = b.trials > 1 ? std::sqrt(m2[i] / (b.trials - 1)) : 0.0;
  }
  return out;
}

}  // namespace rubi::analytics
