#include "models/analytics/preferences.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"

namespace rubi::analytics {
namespace {

// Per activity name, trials pooled; std::map keeps names sorted.
struct Pooled {
  ActivityKind kind = ActivityKind::kGame;
  uint32_t trials = 0;
  double seconds = 0.0;
  uint64_t faces = 0;
  std::array<uint64_t, kNumChannels> above{};
};

std::map<std::string, Pooled> Pool(std::span<const TrialCounts> trials) {
  std::map<std::string, Pooled> pooled;
  for (const TrialCounts& t : trials) {
    auto [it, inserted] = pooled.try_emplace(t.name);
    Pooled& p = it->second;
    if (inserted) p.kind = t.kind;
    ++p.trials;
    p.seconds += t.seconds;
    p.faces += t.faces;
    for (int c = 0; c < kNumChannels; ++c) p.above[c] += t.above[c];
  }
  return pooled;
}

double ScoreOf(const Pooled& p, Channel channel, Score score) {
  const double raw = static_cast<double>(p.above[static_cast<int>(channel)]);
  switch (score) {
    case Score::kRawCount:
      return raw;
    case Score::kNormalized:
      return p.faces > 0 ? raw / static_cast<double>(p.faces) : 0.0;
    case Score::kPerMinute:
      return p.seconds > 0.0 ? raw / (p.seconds / 60.0) : 0.0;
  }
  return raw;
}

std::string JudgeLabel(const JudgeRanking& j, size_t i) {
  return j.judge.empty() ? absl::StrCat("#", i) : absl::StrCat("'", j.judge, "'");
}

}  // namespace

absl::Status ValidateThreshold(double threshold) {
  if (!(threshold > 0.0 && threshold < 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat("threshold must be in (0, 1), got ", threshold));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<TrialCounts>> CountTrials(std::span<const Activity> activities,
                                                     std::span<const Sighting> sightings,
                                                     const TimeRange& range, double threshold) {
  if (absl::Status s = ValidateTimeRange(range); !s.ok()) return s;
  if (absl::Status s = ValidateThreshold(threshold); !s.ok()) return s;
  std::vector<TrialCounts> out;
  absl::flat_hash_map<std::string_view, size_t> index;
  for (const Activity& a : activities) {
    if (!CountsInRange(a, range) || a.kind == ActivityKind::kIdle) continue;
    if (!index.emplace(a.id, out.size()).second) continue;
    TrialCounts t;
    t.activity_id = a.id;
    t.name = a.name;
    t.kind = a.kind;
    t.seconds = ClippedSeconds(a, range);
    out.push_back(std::move(t));
  }
  for (const Sighting& s : sightings) {
    if (!range.Contains(s.time)) continue;
    auto it = index.find(s.activity_id);
    if (it == index.end()) continue;
    TrialCounts& t = out[it->second];
    ++t.faces;
    for (int c = 0; c < kNumChannels; ++c) {
      if (s.channels[c] > threshold) ++t.above[c];
    }
  }
  return out;
}

std::vector<ActivityPreference> ComputePreferences(std::span<const TrialCounts> trials,
                                                   Channel channel) {
  const std::map<std::string, Pooled> pooled = Pool(trials);
  std::vector<ActivityPreference> out;
  std::vector<double> raw, norm;
  for (const auto& [name, p] : pooled) {
    ActivityPreference a;
    a.name = name;
    a.kind = p.kind;
    a.trials = p.trials;
    a.activity_seconds = p.seconds;
    a.faces_seen = p.faces;
    a.raw_count = p.above[static_cast<int>(channel)];
    a.normalized_count = ScoreOf(p, channel, Score::kNormalized);
    a.per_minute = ScoreOf(p, channel, Score::kPerMinute);
    raw.push_back(static_cast<double>(a.raw_count));
    norm.push_back(a.normalized_count);
    out.push_back(std::move(a));
  }
  const std::vector<double> rank_raw = AverageRanks(raw);
  const std::vector<double> rank_norm = AverageRanks(norm);
  for (size_t i = 0; i < out.size(); ++i) {
    out[i].rank_raw = rank_raw[i];
    out[i].rank_normalized = rank_norm[i];
  }
  std::stable_sort(out.begin(), out.end(), [](const auto& x, const auto& y) {
    return x.normalized_count > y.normalized_count;
  });
  return out;
}

absl::StatusOr<RatingsComparison> CompareWithRatings(std::span<const TrialCounts> trials,
                                                     std::span<const JudgeRanking> judges,
                                                     Score score) {
  if (judges.empty()) return absl::InvalidArgumentError("no judges' rankings given");
  RatingsComparison out;
  out.score = score;

  // Judge 0 fixes the set of activities; names sorted for a stable order.
  std::set<std::string> names;
  for (const auto& [name, rank] : judges[0].ranks) names.insert(name);
  const size_t n = names.size();
  if (n < 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("judge ", JudgeLabel(judges[0], 0), " ranks ", n,
                     " activities; a correlation needs at least 3 (n - 2 degrees of freedom)"));
  }
  out.activities.assign(names.begin(), names.end());
  absl::flat_hash_map<std::string, size_t> col;
  for (size_t i = 0; i < n; ++i) col[out.activities[i]] = i;

  absl::flat_hash_set<std::string> judge_names;
  for (size_t j = 0; j < judges.size(); ++j) {
    const JudgeRanking& judge = judges[j];
    const std::string label = JudgeLabel(judge, j);
    if (!judge.judge.empty() && !judge_names.insert(judge.judge).second) {
      return absl::InvalidArgumentError(absl::StrCat("judge ", label, " appears twice"));
    }
    if (judge.ranks.size() != n) {
      return absl::InvalidArgumentError(absl::StrCat(
          "judge ", label, " ranks ", judge.ranks.size(), " activities but judge ",
          JudgeLabel(judges[0], 0), " ranks ", n, "; every judge must rank the same activities"));
    }
    std::vector<double> raw(n, 0.0);
    std::vector<bool> filled(n, false);
    for (const auto& [name, rank] : judge.ranks) {
      auto it = col.find(name);
      if (it == col.end()) {
        return absl::InvalidArgumentError(absl::StrCat("judge ", label, " ranks '", name,
                                                       "', which judge ", JudgeLabel(judges[0], 0),
                                                       " does not rank"));
      }
      if (filled[it->second]) {
        return absl::InvalidArgumentError(
            absl::StrCat("judge ", label, " ranks '", name, "' twice"));
      }
      if (!std::isfinite(rank) || rank < 1.0 || rank > static_cast<double>(n)) {
        return absl::InvalidArgumentError(absl::StrCat("judge ", label, " gives '", name, "' rank ",
                                                       rank, "; ranks must be in [1, ", n, "]"));
      }
      filled[it->second] = true;
      raw[it->second] = rank;
    }
    if (std::all_of(raw.begin(), raw.end(), [&](double r) { return r == raw[0]; })) {
      return absl::InvalidArgumentError(
          absl::StrCat("judge ", label, " ranks every activity equally; nothing to correlate"));
    }
    out.judges.push_back(judge.judge);
    out.judge_ranks.push_back(AverageRanks(raw));
  }

  const std::map<std::string, Pooled> pooled = Pool(trials);
  uint64_t faces = 0;
  for (const std::string& name : out.activities) {
    auto it = pooled.find(name);
    if (it == pooled.end()) {
      return absl::NotFoundError(
          absl::StrCat("activity '", name, "' is ranked but has no ended trial in the time range"));
    }
    faces += it->second.faces;
  }
  if (faces == 0) {
    return absl::FailedPreconditionError(
        "no faces were seen in any ranked activity in the time range; nothing to correlate");
  }
  for (const auto& [name, p] : pooled) {
    if (!col.contains(name)) out.unrated_activities.push_back(name);
  }

  out.mean_ranks.assign(n, 0.0);
  for (const auto& ranks : out.judge_ranks) {
    for (size_t i = 0; i < n; ++i) out.mean_ranks[i] += ranks[i] / judges.size();
  }

  for (Channel channel : kAllChannels) {
    ChannelAgreement agreement;
    agreement.channel = channel;
    for (const std::string& name : out.activities) {
      agreement.scores.push_back(ScoreOf(pooled.at(name), channel, score));
    }
    absl::StatusOr<Correlation> vs_mean = Pearson(agreement.scores, out.mean_ranks);
    if (!vs_mean.ok()) return vs_mean.status();
    agreement.vs_mean = *vs_mean;
    double sum = 0.0;
    int defined = 0;
    for (const auto& ranks : out.judge_ranks) {
      absl::StatusOr<Correlation> c = Pearson(agreement.scores, ranks);
      if (!c.ok()) return c.status();
      agreement.per_judge.push_back(*c);
      if (c->defined) {
        sum += c->r;
        ++defined;
      }
    }
    agreement.mean_r_over_judges = defined > 0 ? sum / defined : 0.0;
    out.channels.push_back(std::move(agreement));
  }

  double pair_sum = 0.0;
  for (size_t a = 0; a < out.judge_ranks.size(); ++a) {
    for (size_t b = a + 1; b < out.judge_ranks.size(); ++b) {
      absl::StatusOr<Correlation> c = Pearson(out.judge_ranks[a], out.judge_ranks[b]);
      if (!c.ok()) return c.status();
      out.judge_pairs.push_back({a, b, *c});
      pair_sum += c->r;
    }
  }
  if (!out.judge_pairs.empty()) out.mean_pairwise_judge_r = pair_sum / out.judge_pairs.size();
  return out;
}

}  // namespace rubi::analytics
