#include "models/analytics/rubigram.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"

namespace rubi::analytics {

PresenceTable::PresenceTable(std::vector<std::string> person_ids)
    : person_ids_(std::move(person_ids)),
      words_(std::max<size_t>(1, (person_ids_.size() + 63) / 64)) {}

absl::StatusOr<PresenceTable> PresenceTable::Create(std::vector<std::string> person_ids) {
  absl::flat_hash_set<std::string> seen;
  for (size_t i = 0; i < person_ids.size(); ++i) {
    if (person_ids[i].empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("person id ", i, " is empty (unknown faces are not RUBIGram people)"));
    }
    if (!seen.insert(person_ids[i]).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("person id '", person_ids[i], "' is repeated"));
    }
  }
  return PresenceTable(std::move(person_ids));
}

absl::StatusOr<size_t> PresenceTable::AddInterval(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("interval duration must be finite and >= 0 seconds, got ", seconds));
  }
  seconds_.push_back(seconds);
  bits_.resize(bits_.size() + words_, 0);
  return seconds_.size() - 1;
}

absl::Status PresenceTable::MarkSeen(size_t row, size_t person) {
  if (row >= seconds_.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("interval row ", row, " out of range (", seconds_.size(), " intervals)"));
  }
  if (person >= person_ids_.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("person index ", person, " out of range (", person_ids_.size(), " people)"));
  }
  bits_[row * words_ + person / 64] |= uint64_t{1} << (person % 64);
  return absl::OkStatus();
}

absl::StatusOr<PresenceTable> BuildPresenceTable(std::span<const Activity> activities,
                                                 std::span<const Sighting> sightings,
                                                 const TimeRange& range, bool include_idle) {
  if (absl::Status s = ValidateTimeRange(range); !s.ok()) return s;
  absl::flat_hash_map<std::string_view, size_t> row_of;
  std::vector<const Activity*> rows;
  for (const Activity& a : activities) {
    if (!CountsInRange(a, range)) continue;
    if (a.kind == ActivityKind::kIdle && !include_idle) continue;
    if (row_of.emplace(a.id, rows.size()).second) rows.push_back(&a);
  }
  // Two passes: the person order must be known before the table exists.
  std::vector<std::pair<size_t, std::string_view>> hits;
  absl::flat_hash_map<std::string_view, size_t> person_of;
  hits.reserve(sightings.size());
  // Sightings arrive grouped by activity and person runs; remembering the
  // last lookup skips most hashing.
  std::string_view last_activity;
  size_t last_row = SIZE_MAX;
  std::string_view last_person;
  for (const Sighting& s : sightings) {
    if (s.person_id.empty() || !range.Contains(s.time)) continue;
    if (last_row == SIZE_MAX || s.activity_id != last_activity) {
      auto it = row_of.find(s.activity_id);
      last_activity = s.activity_id;
      last_row = it == row_of.end() ? SIZE_MAX - 1 : it->second;
    }
    if (last_row == SIZE_MAX - 1) continue;
    if (!hits.empty() && hits.back().first == last_row && s.person_id == last_person) continue;
    hits.emplace_back(last_row, s.person_id);
    last_person = s.person_id;
    person_of.emplace(s.person_id, 0);
  }
  std::vector<std::string> ids;
  ids.reserve(person_of.size());
  for (const auto& [id, unused] : person_of) ids.emplace_back(id);
  std::sort(ids.begin(), ids.end());
  for (size_t i = 0; i < ids.size(); ++i) person_of[ids[i]] = i;

  absl::StatusOr<PresenceTable> table = PresenceTable::Create(ids);
  if (!table.ok()) return table.status();
  for (const Activity* a : rows) {
    if (absl::StatusOr<size_t> r = table->AddInterval(ClippedSeconds(*a, range)); !r.ok()) {
      return r.status();
    }
  }
  for (const auto& [row, person] : hits) {
    if (absl::Status s = table->MarkSeen(row, person_of[person]); !s.ok()) return s;
  }
  return table;
}

RubiGram ComputeRubiGram(const PresenceTable& table, const RubiGramOptions& options) {
  RubiGram out;
  out.weighting = options.weighting;
  const size_t n = table.num_people();
  const size_t m = table.num_intervals();
  std::vector<double> single_w(n, 0.0), single_s(n, 0.0);
  std::vector<uint32_t> single_c(n, 0);
  // Upper triangle stored densely (n x n); n is a classroom, so n^2 is small.
  std::vector<double> joint_w(n * n, 0.0), joint_s(n * n, 0.0);
  std::vector<uint32_t> joint_c(n * n, 0);
  std::vector<size_t> present;
  present.reserve(n);
  double total_w = 0.0;
  for (size_t i = 0; i < m; ++i) {
    const double sec = table.seconds(i);
    const double w = options.weighting == Weighting::kSeconds ? sec : 1.0;
    total_w += w;
    out.total_seconds += sec;
    present.clear();
    std::span<const uint64_t> row = table.Row(i);
    for (size_t word = 0; word < row.size(); ++word) {
      for (uint64_t bits = row[word]; bits != 0; bits &= bits - 1) {
        present.push_back(word * 64 + static_cast<size_t>(std::countr_zero(bits)));
      }
    }
    for (size_t k = 0; k < present.size(); ++k) {
      const size_t a = present[k];
      single_w[a] += w;
      single_s[a] += sec;
      ++single_c[a];
      const size_t base = a * n;
      for (size_t l = k + 1; l < present.size(); ++l) {
        const size_t idx = base + present[l];
        joint_w[idx] += w;
        joint_s[idx] += sec;
        ++joint_c[idx];
      }
    }
  }
  out.total_intervals = static_cast<uint32_t>(m);
  if (total_w <= 0.0) return out;

  std::vector<size_t> kept;
  for (size_t a = 0; a < n; ++a) {
    if (single_c[a] == 0 || single_c[a] < options.min_support) continue;
    kept.push_back(a);
    out.nodes.push_back({table.person_ids()[a], single_w[a] / total_w, single_c[a], single_s[a]});
  }
  for (size_t i = 0; i < kept.size(); ++i) {
    for (size_t j = i + 1; j < kept.size(); ++j) {
      const size_t idx = kept[i] * n + kept[j];
      RubiGramEdge e;
      e.a = i;
      e.b = j;
      e.p_joint = joint_w[idx] / total_w;
      e.chance_corrected = e.p_joint - out.nodes[i].p * out.nodes[j].p;
      e.intervals_together = joint_c[idx];
      e.seconds_together = joint_s[idx];
      out.edges.push_back(e);
    }
  }
  return out;
}

}  // namespace rubi::analytics
