#include "server/analytics_engine.h"

#include <algorithm>
#include <map>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "models/analytics/preferences.h"
#include "models/analytics/rubigram.h"
#include "models/analytics/timeline.h"
#include "server/classroom_engine.h"
#include "server/limits.h"
#include "server/proto_time.h"
#include "server/request_limits.h"

namespace rubi::server {
namespace {

namespace an = analytics;

absl::StatusOr<an::Channel> ToChannel(v1::ExpressionChannel c) {
  if (c == v1::EXPRESSION_CHANNEL_UNSPECIFIED) return an::Channel::kJoy;
  if (c < v1::EXPRESSION_CHANNEL_ANGER || c > v1::EXPRESSION_CHANNEL_NEUTRAL) {
    return absl::InvalidArgumentError(absl::StrCat("channel = ", c, " is not a channel (1-7)"));
  }
  return static_cast<an::Channel>(c - 1);
}

v1::ExpressionChannel FromChannel(an::Channel c) {
  return static_cast<v1::ExpressionChannel>(static_cast<int>(c) + 1);
}

double ToThreshold(double t) { return t == 0.0 ? an::kDefaultThreshold : t; }

// The request's counting and adults flag as a store filter.
absl::StatusOr<SightingFilter> ToFilter(v1::Counting counting, bool include_adults,
                                        absl::Duration bin) {
  SightingFilter f;
  f.include_adults = include_adults;
  switch (counting) {
    case v1::COUNTING_UNSPECIFIED:
    case v1::COUNTING_PRESENCES:
      f.presence_bin = bin;
      break;
    case v1::COUNTING_SIGHTINGS:
      f.presence_bin = absl::ZeroDuration();
      break;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "counting = ", counting, " is not COUNTING_PRESENCES (1) or COUNTING_SIGHTINGS (2)"));
  }
  return f;
}

// What a response says it counted.
template <typename Response>
void SetCounting(const SightingFilter& f, Response* resp) {
  const bool presences = f.presence_bin > absl::ZeroDuration();
  resp->set_counting(presences ? v1::COUNTING_PRESENCES : v1::COUNTING_SIGHTINGS);
  resp->set_presence_bin_seconds(presences ? absl::ToDoubleSeconds(f.presence_bin) : 0.0);
  resp->set_include_adults(f.include_adults);
}

void ToProto(const an::Correlation& c, v1::Correlation* o) {
  o->set_r(c.r);
  o->set_p_two_tailed(c.p_two_tailed);
  o->set_n(static_cast<uint32_t>(c.n));
  o->set_degrees_of_freedom(static_cast<uint32_t>(c.degrees_of_freedom));
  o->set_defined(c.defined);
}

}  // namespace

absl::StatusOr<std::vector<an::Activity>> AnalyticsEngine::Trials(const std::string& classroom,
                                                                  const an::TimeRange& range,
                                                                  const std::string& name) {
  if (absl::Status s = CheckClassroomKnown(store_, classroom); !s.ok()) return s;
  auto all = store_->ListActivities(classroom, range, name, /*count_sightings=*/false);
  if (!all.ok()) return all.status();
  std::vector<an::Activity> out;
  for (ActivityRecord& r : *all) {
    if (r.activity.kind != an::ActivityKind::kIdle && an::CountsInRange(r.activity, range)) {
      out.push_back(std::move(r.activity));
    }
  }
  return out;
}

absl::StatusOr<std::vector<an::TrialCounts>> AnalyticsEngine::Counts(const std::string& classroom,
                                                                     const an::TimeRange& range,
                                                                     double threshold,
                                                                     const SightingFilter& filter) {
  if (absl::Status s = an::ValidateThreshold(threshold); !s.ok()) return s;
  auto trials = Trials(classroom, range);
  if (!trials.ok()) return trials.status();
  std::vector<an::TrialCounts> out;
  absl::flat_hash_map<std::string, size_t> index;
  for (const an::Activity& a : *trials) {
    an::TrialCounts t;
    t.activity_id = a.id;
    t.name = a.name;
    t.kind = a.kind;
    t.seconds = an::ClippedSeconds(a, range);
    index[a.id] = out.size();
    out.push_back(std::move(t));
  }
  auto counts = store_->ExpressionCounts(classroom, range, threshold, filter);
  if (!counts.ok()) return counts.status();
  for (const ActivityExpressionCounts& c : *counts) {
    auto it = index.find(c.activity_id);
    if (it == index.end()) continue;
    out[it->second].faces = c.faces;
    out[it->second].above = c.above;
  }
  return out;
}

absl::Status AnalyticsEngine::GetRubiGram(const Caller& caller, const v1::GetRubiGramRequest& req,
                                          v1::RubiGram* resp) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  auto range = ToRange(req.range());
  if (!range.ok()) return range.status();
  if (req.weighting() > v1::RUBIGRAM_WEIGHTING_SECONDS || req.weighting() < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("weighting = ", req.weighting(), " is not INTERVALS (1) or SECONDS (2)"));
  }
  auto trials = Trials(req.classroom_id(), *range);
  if (!trials.ok()) return trials.status();
  auto people = store_->ListPeople(req.classroom_id());
  if (!people.ok()) return people.status();
  std::vector<std::string> ids;
  absl::flat_hash_map<int64_t, size_t> column;
  std::map<std::string, std::string> names;
  for (const PersonRecord& p : *people) {
    // Adults and teachers are no RUBIGram nodes unless asked for.
    if (!req.include_adults() && (p.role == "adult" || p.role == "teacher")) continue;
    std::string id = PersonIdString(p.id);
    names[id] = p.name;
    column[p.id] = ids.size();
    ids.push_back(std::move(id));
  }
  auto table = an::PresenceTable::Create(ids);
  if (!table.ok()) return table.status();
  absl::flat_hash_map<std::string, size_t> row;
  row.reserve(trials->size());
  for (const an::Activity& a : *trials) {
    auto r = table->AddInterval(an::ClippedSeconds(a, *range));
    if (!r.ok()) return r.status();
    row[a.id] = *r;
  }
  auto presence = store_->Presence(req.classroom_id(), *range);
  if (!presence.ok()) return presence.status();
  for (const auto& [activity_id, person_id] : *presence) {
    auto r = row.find(activity_id);
    auto p = column.find(person_id);
    if (r == row.end() || p == column.end()) continue;
    if (absl::Status s = table->MarkSeen(r->second, p->second); !s.ok()) return s;
  }
  an::RubiGramOptions options;
  options.weighting = req.weighting() == v1::RUBIGRAM_WEIGHTING_SECONDS ? an::Weighting::kSeconds
                                                                        : an::Weighting::kIntervals;
  options.min_support = req.min_support();
  const an::RubiGram g = an::ComputeRubiGram(*table, options);
  if (absl::Status s =
          CheckListed(static_cast<int64_t>(g.nodes.size()), "people (RubiGram nodes)",
                      kMaxRubiGramNodes, "raise min_support or narrow range and ask again");
      !s.ok()) {
    return s;
  }
  resp->set_weighting(options.weighting == an::Weighting::kSeconds
                          ? v1::RUBIGRAM_WEIGHTING_SECONDS
                          : v1::RUBIGRAM_WEIGHTING_INTERVALS);
  resp->set_include_adults(req.include_adults());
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
  return absl::OkStatus();
}

absl::Status AnalyticsEngine::GetActivityPreferences(const Caller& caller,
                                                     const v1::GetActivityPreferencesRequest& req,
                                                     v1::ActivityPreferences* resp) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  auto range = ToRange(req.range());
  if (!range.ok()) return range.status();
  auto channel = ToChannel(req.channel());
  if (!channel.ok()) return channel.status();
  const double threshold = ToThreshold(req.threshold());
  auto filter = ToFilter(req.counting(), req.include_adults(), kPresenceBin);
  if (!filter.ok()) return filter.status();
  auto counts = Counts(req.classroom_id(), *range, threshold, *filter);
  if (!counts.ok()) return counts.status();
  resp->set_channel(FromChannel(*channel));
  resp->set_threshold(threshold);
  SetCounting(*filter, resp);
  const auto preferences = an::ComputePreferences(*counts, *channel);
  if (absl::Status s = CheckListed(static_cast<int64_t>(preferences.size()), "activity names",
                                   kMaxPreferenceActivities, "narrow range and ask again");
      !s.ok()) {
    return s;
  }
  for (const auto& p : preferences) {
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
  return absl::OkStatus();
}

absl::Status AnalyticsEngine::CompareWithRatings(const Caller& caller,
                                                 const v1::CompareWithRatingsRequest& req,
                                                 v1::RatingsComparison* resp) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  auto range = ToRange(req.range());
  if (!range.ok()) return range.status();
  an::Score score = an::Score::kRawCount;
  switch (req.score()) {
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
      return absl::InvalidArgumentError(
          absl::StrCat("score = ", req.score(), " is not a PreferenceScore (1-3)"));
  }
  std::vector<an::JudgeRanking> judges;
  for (const auto& j : req.judges()) {
    an::JudgeRanking r;
    r.judge = j.judge();
    for (const auto& [name, rank] : j.ranks()) r.ranks.emplace_back(name, rank);
    std::sort(r.ranks.begin(), r.ranks.end());
    judges.push_back(std::move(r));
  }
  const double threshold = ToThreshold(req.threshold());
  auto filter = ToFilter(req.counting(), req.include_adults(), kPresenceBin);
  if (!filter.ok()) return filter.status();
  auto counts = Counts(req.classroom_id(), *range, threshold, *filter);
  if (!counts.ok()) return counts.status();
  SetCounting(*filter, resp);
  auto cmp = an::CompareWithRatings(*counts, judges, score);
  if (!cmp.ok()) return cmp.status();
  resp->set_score(req.score() == v1::PREFERENCE_SCORE_UNSPECIFIED ? v1::PREFERENCE_SCORE_RAW_COUNT
                                                                  : req.score());
  resp->set_threshold(threshold);
  for (const auto& a : cmp->activities) resp->add_activities(a);
  for (double m : cmp->mean_ranks) resp->add_mean_ranks(m);
  for (const auto& ch : cmp->channels) {
    auto* o = resp->add_channels();
    o->set_channel(FromChannel(ch.channel));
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
  return absl::OkStatus();
}

absl::Status AnalyticsEngine::GetExpressionTimeline(const Caller& caller,
                                                    const v1::GetExpressionTimelineRequest& req,
                                                    v1::ExpressionTimeline* resp) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  auto range = ToRange(req.range());
  if (!range.ok()) return range.status();
  auto channel = ToChannel(req.channel());
  if (!channel.ok()) return channel.status();
  if (req.activity_name().empty()) return absl::InvalidArgumentError("activity_name is empty");
  auto filter = ToFilter(req.counting(), req.include_adults(), kPresenceBin);
  if (!filter.ok()) return filter.status();
  auto acts = Trials(req.classroom_id(), *range, req.activity_name());
  if (!acts.ok()) return acts.status();
  if (acts->empty()) {
    return absl::NotFoundError(
        absl::StrCat("activity '", req.activity_name(), "' has no ended trial in the range"));
  }
  std::vector<an::TimelineTrial> trials;
  for (const an::Activity& a : *acts) {
    an::TimelineTrial t;
    t.activity_id = a.id;
    t.seconds = absl::ToDoubleSeconds(a.end - a.start);
    auto samples = store_->ChannelSamples(req.classroom_id(), a.id, *channel, *range, *filter);
    if (!samples.ok()) return samples.status();
    for (const ChannelSample& s : *samples) {
      t.samples.emplace_back(absl::ToDoubleSeconds(s.capture_time - a.start), s.value);
    }
    trials.push_back(std::move(t));
  }
  auto tl = an::ComputeTimeline(trials, req.bin_width_seconds());
  if (!tl.ok()) return tl.status();
  resp->set_activity_name(req.activity_name());
  SetCounting(*filter, resp);
  resp->set_channel(FromChannel(*channel));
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
  return absl::OkStatus();
}

absl::Status AnalyticsEngine::GetPersonSummary(const Caller& caller,
                                               const v1::GetPersonSummaryRequest& req,
                                               v1::PersonSummary* resp) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  auto person_id = ParsePersonId(req.person_id(), "person_id");
  if (!person_id.ok()) return person_id.status();
  auto range = ToRange(req.range());
  if (!range.ok()) return range.status();
  if (req.faces() > kMaxSummaryFaces) {
    return absl::InvalidArgumentError(
        absl::StrCat("faces = ", req.faces(), " is above ", kMaxSummaryFaces, "; ask for fewer"));
  }
  const size_t faces = req.faces() == 0 ? 5 : req.faces();
  const double threshold = ToThreshold(req.threshold());
  if (absl::Status s = an::ValidateThreshold(threshold); !s.ok()) return s;
  auto person = store_->GetPerson(*person_id);
  if (!person.ok()) return person.status();
  if (absl::Status s = caller.CheckClassroom(person->classroom); !s.ok()) return s;
  const std::string& classroom = person->classroom;

  auto trials = Trials(classroom, *range);
  if (!trials.ok()) return trials.status();
  absl::flat_hash_map<std::string, const an::Activity*> trial;
  for (const an::Activity& a : *trials) trial[a.id] = &a;

  // Time with RUBI per day: the trials the child was present in.
  auto presence = store_->Presence(classroom, *range);
  if (!presence.ok()) return presence.status();
  std::map<std::string, std::pair<double, uint32_t>> days;
  for (const auto& [activity_id, pid] : *presence) {
    if (pid != *person_id) continue;
    auto it = trial.find(activity_id);
    if (it == trial.end()) continue;
    auto& d = days[absl::FormatTime("%Y-%m-%d", it->second->start, absl::UTCTimeZone())];
    d.first += an::ClippedSeconds(*it->second, *range);
    d.second += 1;
  }

  // The class's faces per activity name.
  struct Joy {
    uint64_t class_faces = 0, class_above = 0, child_faces = 0, child_above = 0;
    double child_joy_sum = 0;
  };
  std::map<std::string, Joy> joy;
  auto counts = store_->ExpressionCounts(classroom, *range, threshold);
  if (!counts.ok()) return counts.status();
  const size_t joy_channel = static_cast<size_t>(an::Channel::kJoy);
  for (const ActivityExpressionCounts& c : *counts) {
    auto it = trial.find(c.activity_id);
    if (it == trial.end()) continue;
    Joy& j = joy[it->second->name];
    j.class_faces += c.faces;
    j.class_above += c.above[joy_channel];
  }

  // The child's sightings, page by page.
  struct Face {
    int64_t id;
    double joy;
    const SightingRecord* record;
  };
  std::vector<ExportedSighting> sightings;
  int64_t after = 0;
  bool more = true;
  while (more && sightings.size() < static_cast<size_t>(kMaxSummarySightings)) {
    const int page = std::min<int>(1000, kMaxSummarySightings - static_cast<int>(sightings.size()));
    auto exported = store_->ExportPerson(*person_id, after, page);
    if (!exported.ok()) return exported.status();
    more = exported->more_sightings;
    if (exported->sightings.empty()) break;
    after = exported->sightings.back().id;
    for (ExportedSighting& s : exported->sightings) {
      if (!range->Contains(s.record.capture_time) || !trial.count(s.record.activity_id)) continue;
      if (!store_thumbnails_) s.record.thumbnail.clear();
      s.record.feature.clear();
      sightings.push_back(std::move(s));
    }
  }
  std::vector<Face> with_thumbnail;
  for (const ExportedSighting& s : sightings) {
    const double j = s.record.expressions[joy_channel];
    Joy& a = joy[trial[s.record.activity_id]->name];
    a.child_faces += 1;
    a.child_above += j > threshold ? 1 : 0;
    a.child_joy_sum += j;
    if (store_thumbnails_ && !s.record.thumbnail.empty()) {
      with_thumbnail.push_back({s.id, j, &s.record});
    }
  }

  resp->set_person_id(PersonIdString(person->id));
  resp->set_classroom_id(classroom);
  resp->set_name(person->name);
  resp->set_threshold(threshold);
  resp->set_thumbnails_enabled(store_thumbnails_);
  resp->set_sightings_read(sightings.size());
  resp->set_sightings_truncated(more);
  for (const auto& [day, d] : days) {
    auto* o = resp->add_days();
    o->set_day(day);
    o->set_seconds(d.first);
    o->set_activities(d.second);
  }
  for (const auto& [name, j] : joy) {
    auto* o = resp->add_activities();
    o->set_name(name);
    o->set_child_faces(j.child_faces);
    o->set_child_share(j.child_faces ? static_cast<double>(j.child_above) / j.child_faces : 0.0);
    o->set_child_mean_joy(j.child_faces ? j.child_joy_sum / j.child_faces : 0.0);
    o->set_class_faces(j.class_faces);
    o->set_class_share(j.class_faces ? static_cast<double>(j.class_above) / j.class_faces : 0.0);
  }
  // Ties by sighting id, so the answer is the same on every call.
  auto add = [&](const Face& f, v1::SummaryFace* o) {
    o->set_sighting_id(SightingIdString(f.id));
    FromTime(f.record->capture_time, o->mutable_capture_time());
    o->set_activity_id(f.record->activity_id);
    o->set_activity_name(trial[f.record->activity_id]->name);
    o->set_joy(f.joy);
  };
  std::sort(with_thumbnail.begin(), with_thumbnail.end(), [](const Face& a, const Face& b) {
    return a.joy != b.joy ? a.joy > b.joy : a.id < b.id;
  });
  const size_t n = std::min(faces, with_thumbnail.size());
  for (size_t i = 0; i < n; ++i) add(with_thumbnail[i], resp->add_top_joy());
  for (size_t i = 0; i < n; ++i) {
    add(with_thumbnail[with_thumbnail.size() - 1 - i], resp->add_bottom_joy());
  }
  return absl::OkStatus();
}

absl::Status AnalyticsEngine::GetFaceThumbnail(const Caller& caller,
                                               const v1::GetFaceThumbnailRequest& req,
                                               v1::FaceThumbnail* resp) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  auto id = ParseSightingId(req.sighting_id(), "sighting_id");
  if (!id.ok()) return id.status();
  if (!store_thumbnails_) {
    return absl::FailedPreconditionError(
        "rubid does not store face thumbnails (privacy.store_thumbnails: false); a teacher who "
        "wants faces shown turns it on in rubid.yaml");
  }
  auto sighting = store_->GetSighting(*id);
  if (!sighting.ok()) return sighting.status();
  if (absl::Status s = caller.CheckClassroom(sighting->classroom); !s.ok()) return s;
  if (sighting->thumbnail.empty()) {
    return absl::NotFoundError(absl::StrCat(
        "sighting ", SightingIdString(*id),
        " has no thumbnail (captured before thumbnails were on, or cleared by retention)"));
  }
  resp->set_sighting_id(SightingIdString(*id));
  resp->set_classroom_id(sighting->classroom);
  if (sighting->person_id) resp->set_person_id(PersonIdString(*sighting->person_id));
  FromTime(sighting->capture_time, resp->mutable_capture_time());
  resp->set_activity_id(sighting->activity_id);
  resp->set_jpeg(std::move(sighting->thumbnail));
  return absl::OkStatus();
}

}  // namespace rubi::server
