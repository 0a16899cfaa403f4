#include "server/analytics_service.h"

#include <algorithm>
#include <map>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "models/analytics/preferences.h"
#include "models/analytics/rubigram.h"
#include "models/analytics/timeline.h"
#include "server/classroom_service.h"
#include "server/presence_query.h"
#include "server/sql_util.h"
#include "server/status.h"

namespace rubi::server {
namespace {

namespace an = analytics;

int64_t Lo(const an::TimeRange& r) {
  return r.from == absl::InfinitePast() ? -(int64_t{1} << 62) : absl::ToUnixMicros(r.from);
}
int64_t Hi(const an::TimeRange& r) {
  return r.to == absl::InfiniteFuture() ? (int64_t{1} << 62) : absl::ToUnixMicros(r.to);
}

absl::StatusOr<an::Channel> ToChannel(v1::ExpressionChannel c) {
  if (c == v1::EXPRESSION_CHANNEL_UNSPECIFIED) return an::Channel::kJoy;
  if (c < v1::EXPRESSION_CHANNEL_ANGER || c > v1::EXPRESSION_CHANNEL_NEUTRAL) {
    return absl::InvalidArgumentError(absl::StrCat("channel = ", c, " is not a channel (1-7)"));
  }
  return static_cast<an::Channel>(c - 1);
}

double ToThreshold(double t) { return t == 0.0 ? an::kDefaultThreshold : t; }

// Ended, non-idle activities that count in the range (the analysed trials).
absl::StatusOr<std::vector<an::Activity>> Trials(sqlite3* db, const std::string& classroom,
                                                 const an::TimeRange& range,
                                                 const std::string& name = "") {
  if (auto s = CheckClassroomKnown(db, classroom); !s.ok()) return s;
  auto all = LoadActivities(db, classroom, range, name);
  if (!all.ok()) return all.status();
  std::vector<an::Activity> out;
  for (auto& a : *all) {
    if (a.kind != an::ActivityKind::kIdle && an::CountsInRange(a, range)) out.push_back(a);
  }
  return out;
}

absl::StatusOr<std::vector<an::TrialCounts>> Counts(sqlite3* db, const std::string& classroom,
                                                    const an::TimeRange& range, double threshold) {
  if (auto s = an::ValidateThreshold(threshold); !s.ok()) return s;
  auto trials = Trials(db, classroom, range);
  if (!trials.ok()) return trials.status();
  std::map<std::string, an::TrialCounts> by_id;
  std::vector<std::string> order;
  for (const auto& a : *trials) {
    an::TrialCounts t;
    t.activity_id = a.id;
    t.name = a.name;
    t.kind = a.kind;
    t.seconds = an::ClippedSeconds(a, range);
    by_id[a.id] = t;
    order.push_back(a.id);
  }
  sql::Stmt q(db,
              "SELECT activity_id, COUNT(*), SUM(anger > ?4), SUM(disgust > ?4), SUM(fear > ?4), "
              "SUM(joy > ?4), SUM(sadness > ?4), SUM(surprise > ?4), SUM(neutral > ?4) "
              "FROM sightings WHERE classroom = ?1 AND activity_id != '' AND capture_time >= ?2 "
              "AND capture_time < ?3 GROUP BY activity_id");
  q.Text(1, classroom);
  q.Int(2, Lo(range));
  q.Int(3, Hi(range));
  q.Real(4, threshold);
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    auto it = by_id.find(q.ColText(0));
    if (it == by_id.end()) continue;
    it->second.faces = static_cast<uint64_t>(q.ColInt(1));
    for (int c = 0; c < an::kNumChannels; ++c) {
      it->second.above[c] = static_cast<uint64_t>(q.ColInt(2 + c));
    }
  }
  if (rc != SQLITE_DONE) return q.Error("counting sightings per activity");
  std::vector<an::TrialCounts> out;
  for (const auto& id : order) out.push_back(by_id[id]);
  return out;
}

}  // namespace

grpc::Status AnalyticsService::GetRubiGram(grpc::ServerContext* ctx,
                                           const v1::GetRubiGramRequest* req, v1::RubiGram* resp) {
  if (grpc::Status a = Authorize(*auth_, *ctx, Audience::kTeacher, "rubi.v1.Analytics/GetRubiGram");
      !a.ok()) {
    return a;
  }
  auto range = ToRange(req->range());
  if (!range.ok()) return ToGrpcStatus(range.status());
  if (req->weighting() > v1::RUBIGRAM_WEIGHTING_SECONDS || req->weighting() < 0) {
    return ToGrpcStatus(absl::InvalidArgumentError(
        absl::StrCat("weighting = ", req->weighting(), " is not INTERVALS (1) or SECONDS (2)")));
  }
  std::map<std::string, std::string> names;
  absl::StatusOr<an::PresenceTable> table = absl::UnknownError("unset");
  absl::Status st = store_->WithDatabase([&](sqlite3* db) -> absl::Status {
    auto trials = Trials(db, req->classroom_id(), *range);
    if (!trials.ok()) return trials.status();
    std::vector<std::string> ids;
    absl::flat_hash_map<int64_t, size_t> person_index;
    {
      sql::Stmt q(db, "SELECT id, name FROM people WHERE classroom = ?1 ORDER BY id");
      q.Text(1, req->classroom_id());
      while (q.Step() == SQLITE_ROW) {
        std::string id = PersonIdString(q.ColInt(0));
        names[id] = q.ColText(1);
        person_index[q.ColInt(0)] = ids.size();
        ids.push_back(id);
      }
    }
    table = an::PresenceTable::Create(ids);
    if (!table.ok()) return table.status();
    absl::flat_hash_map<std::string, size_t> row;
    row.reserve(trials->size());
    for (const auto& a : *trials) {
      auto r = table->AddInterval(an::ClippedSeconds(a, *range));
      if (!r.ok()) return r.status();
      row[a.id] = *r;
    }
    return MarkPresence(db, req->classroom_id(), Lo(*range), Hi(*range), row, person_index,
                        &*table);
  });
  if (!st.ok()) return ToGrpcStatus(st);
  an::RubiGramOptions options;
  options.weighting = req->weighting() == v1::RUBIGRAM_WEIGHTING_SECONDS
                          ? an::Weighting::kSeconds
                          : an::Weighting::kIntervals;
  options.min_support = req->min_support();
  const an::RubiGram g = an::ComputeRubiGram(*table, options);
  resp->set_weighting(options.weighting == an::Weighting::kSeconds
                          ? v1::RUBIGRAM_WEIGHTING_SECONDS
                          : v1::RUBIGRAM_WEIGHTING_INTERVALS);
  resp->set_total_intervals(g.total_intervals);
  resp->set_total_seconds(g.total_seconds);
  for (const auto& n : g.nodes) {
    auto* o = resp->add_nodes();
    o->set_person_id(n.person_id);
    o->set_name(names[n.person_id]);
    o->set_p(n.p);
    o->set_intervals(n.intervals);
    o->set_seconds_with_rubi(n.seconds_with_rubi);
  }
  for (const auto& e : g.edges) {
    auto* o = resp->add_edges();
    o->set_person_id_a(g.nodes[e.a].person_id);
    o->set_person_id_b(g.nodes[e.b].person_id);
    o->set_p_joint(e.p_joint);
    o->set_chance_corrected(e.chance_corrected);
    o->set_intervals_together(e.intervals_together);
    o->set_seconds_together(e.seconds_together);
  }
  return grpc::Status::OK;
}

grpc::Status AnalyticsService::GetActivityPreferences(grpc::ServerContext* ctx,
                                                      const v1::GetActivityPreferencesRequest* req,
                                                      v1::ActivityPreferences* resp) {
  if (grpc::Status a =
          Authorize(*auth_, *ctx, Audience::kTeacher, "rubi.v1.Analytics/GetActivityPreferences");
      !a.ok()) {
    return a;
  }
  auto range = ToRange(req->range());
  if (!range.ok()) return ToGrpcStatus(range.status());
  auto channel = ToChannel(req->channel());
  if (!channel.ok()) return ToGrpcStatus(channel.status());
  const double threshold = ToThreshold(req->threshold());
  absl::StatusOr<std::vector<an::TrialCounts>> counts = absl::UnknownError("unset");
  absl::Status st = store_->WithDatabase([&](sqlite3* db) -> absl::Status {
    counts = Counts(db, req->classroom_id(), *range, threshold);
    return counts.status();
  });
  if (!st.ok()) return ToGrpcStatus(st);
  resp->set_channel(static_cast<v1::ExpressionChannel>(static_cast<int>(*channel) + 1));
  resp->set_threshold(threshold);
  for (const auto& p : an::ComputePreferences(*counts, *channel)) {
    auto* o = resp->add_activities();
    o->set_name(p.name);
    o->set_kind(static_cast<v1::ActivityKind>(p.kind));
    o->set_trials(p.trials);
    o->set_activity_seconds(p.activity_seconds);
    o->set_faces_seen(p.faces_seen);
    o->set_raw_count(p.raw_count);
    o->set_normalized_count(p.normalized_count);
    o->set_per_minute(p.per_minute);
    o->set_rank_normalized(p.rank_normalized);
    o->set_rank_raw(p.rank_raw);
  }
  return grpc::Status::OK;
}

namespace {
void ToProto(const an::Correlation& c, v1::Correlation* o) {
  o->set_r(c.r);
  o->set_p_two_tailed(c.p_two_tailed);
  o->set_n(static_cast<uint32_t>(c.n));
  o->set_degrees_of_freedom(static_cast<uint32_t>(c.degrees_of_freedom));
  o->set_defined(c.defined);
}
}  // namespace

grpc::Status AnalyticsService::CompareWithRatings(grpc::ServerContext* ctx,
                                                  const v1::CompareWithRatingsRequest* req,
                                                  v1::RatingsComparison* resp) {
  if (grpc::Status a =
          Authorize(*auth_, *ctx, Audience::kTeacher, "rubi.v1.Analytics/CompareWithRatings");
      !a.ok()) {
    return a;
  }
  auto range = ToRange(req->range());
  if (!range.ok()) return ToGrpcStatus(range.status());
  an::Score score = an::Score::kRawCount;
  switch (req->score()) {
    case v1::PREFERENCE_SCORE_UNSPECIFIED:
    case v1::PREFERENCE_SCORE_RAW_COUNT:
      break;
    case v1::PREFERENCE_SCORE_NORMALIZED:
      score = an::Score::kNormalized;
      break;
    case v1::PREFERENCE_SCORE_PER_MINUTE:
      score = an::Score::kPerMinute;
      break;
    default:
      return ToGrpcStatus(absl::InvalidArgumentError(
          absl::StrCat("score = ", req->score(), " is not a PreferenceScore (1-3)")));
  }
  std::vector<an::JudgeRanking> judges;
  for (const auto& j : req->judges()) {
    an::JudgeRanking r;
    r.judge = j.judge();
    for (const auto& [name, rank] : j.ranks()) r.ranks.emplace_back(name, rank);
    std::sort(r.ranks.begin(), r.ranks.end());
    judges.push_back(std::move(r));
  }
  const double threshold = ToThreshold(req->threshold());
  absl::StatusOr<std::vector<an::TrialCounts>> counts = absl::UnknownError("unset");
  absl::Status st = store_->WithDatabase([&](sqlite3* db) -> absl::Status {
    counts = Counts(db, req->classroom_id(), *range, threshold);
    return counts.status();
  });
  if (!st.ok()) return ToGrpcStatus(st);
  auto cmp = an::CompareWithRatings(*counts, judges, score);
  if (!cmp.ok()) return ToGrpcStatus(cmp.status());
  resp->set_score(req->score() == v1::PREFERENCE_SCORE_UNSPECIFIED ? v1::PREFERENCE_SCORE_RAW_COUNT
                                                                   : req->score());
  resp->set_threshold(threshold);
  for (const auto& a : cmp->activities) resp->add_activities(a);
  for (double m : cmp->mean_ranks) resp->add_mean_ranks(m);
  for (const auto& ch : cmp->channels) {
    auto* o = resp->add_channels();
    o->set_channel(static_cast<v1::ExpressionChannel>(static_cast<int>(ch.channel) + 1));
    ToProto(ch.vs_mean, o->mutable_vs_mean());
    for (size_t j = 0; j < ch.per_judge.size(); ++j) {
      auto* pj = o->add_per_judge();
      pj->set_judge(cmp->judges[j]);
      ToProto(ch.per_judge[j], pj->mutable_correlation());
    }
    o->set_mean_r_over_judges(ch.mean_r_over_judges);
    for (double s : ch.scores) o->add_scores(s);
  }
  for (const auto& p : cmp->judge_pairs) {
    auto* o = resp->add_judge_pairs();
    o->set_judge_a(cmp->judges[p.a]);
    o->set_judge_b(cmp->judges[p.b]);
    ToProto(p.correlation, o->mutable_correlation());
  }
  resp->set_mean_pairwise_judge_r(cmp->mean_pairwise_judge_r);
  for (const auto& u : cmp->unrated_activities) resp->add_unrated_activities(u);
  return grpc::Status::OK;
}

grpc::Status AnalyticsService::GetExpressionTimeline(grpc::ServerContext* ctx,
                                                     const v1::GetExpressionTimelineRequest* req,
                                                     v1::ExpressionTimeline* resp) {
  if (grpc::Status a =
          Authorize(*auth_, *ctx, Audience::kTeacher, "rubi.v1.Analytics/GetExpressionTimeline");
      !a.ok()) {
    return a;
  }
  auto range = ToRange(req->range());
  if (!range.ok()) return ToGrpcStatus(range.status());
  auto channel = ToChannel(req->channel());
  if (!channel.ok()) return ToGrpcStatus(channel.status());
  if (req->activity_name().empty()) {
    return ToGrpcStatus(absl::InvalidArgumentError("activity_name is empty"));
  }
  std::vector<an::TimelineTrial> trials;
  absl::Status st = store_->WithDatabase([&](sqlite3* db) -> absl::Status {
    auto acts = Trials(db, req->classroom_id(), *range, req->activity_name());
    if (!acts.ok()) return acts.status();
    if (acts->empty()) {
      return absl::NotFoundError(
          absl::StrCat("activity '", req->activity_name(), "' has no ended trial in the range"));
    }
    // The channel name is one of seven fixed column names, never user text.
    const std::string sql = absl::StrCat(
        "SELECT capture_time, ", an::ChannelName(*channel),
        " FROM sightings WHERE classroom = ?1 AND activity_id = ?2 AND capture_time >= ?3 AND "
        "capture_time < ?4");
    for (const auto& a : *acts) {
      an::TimelineTrial t;
      t.activity_id = a.id;
      t.seconds = absl::ToDoubleSeconds(a.end - a.start);
      sql::Stmt one(db, sql.c_str());
      one.Text(1, req->classroom_id());
      one.Text(2, a.id);
      one.Int(3, Lo(*range));
      one.Int(4, Hi(*range));
      int rc;
      while ((rc = one.Step()) == SQLITE_ROW) {
        const double off = absl::ToDoubleSeconds(absl::FromUnixMicros(one.ColInt(0)) - a.start);
        t.samples.emplace_back(off, static_cast<float>(one.ColReal(1)));
      }
      if (rc != SQLITE_DONE) return one.Error("reading the timeline");
      trials.push_back(std::move(t));
    }
    return absl::OkStatus();
  });
  if (!st.ok()) return ToGrpcStatus(st);
  auto tl = an::ComputeTimeline(trials, req->bin_width_seconds());
  if (!tl.ok()) return ToGrpcStatus(tl.status());
  resp->set_activity_name(req->activity_name());
  resp->set_channel(static_cast<v1::ExpressionChannel>(static_cast<int>(*channel) + 1));
  resp->set_bin_width_seconds(tl->bin_width_seconds);
  resp->set_trials(tl->trials);
  for (const auto& b : tl->bins) {
    auto* o = resp->add_bins();
    o->set_start_offset_seconds(b.start_offset_seconds);
    o->set_mean(b.mean);
    o->set_std(b.std);
    o->set_trials(b.trials);
    o->set_trials_running(b.trials_running);
    o->set_sightings(b.sightings);
  }
  return grpc::Status::OK;
}

}  // namespace rubi::server
