// AnalyticsEngine: the transport-independent body of rubi.v1.Analytics
// (analytics.proto; definitions in docs/analytics.md). Read-only.
//
//   request -> validate + translate -> the classroom's trials (ended,
//   non-idle activities counting in the range; Store::ListActivities) ->
//   pre-aggregated facts from the store (Store::Presence for the RUBIGram,
//   Store::ExpressionCounts for preferences and ratings,
//   Store::ChannelSamples for timelines) -> models/analytics -> response.
//
// Limits (server/limits.h), before any store read: every string and
// repeated field of the request (CheckRequestLimits; CompareWithRatings at
// most kMaxJudges judges of kMaxRanksPerJudge activities, names at most
// kMaxNameBytes), INVALID_ARGUMENT naming the field. Responses: a RubiGram
// of more than kMaxRubiGramNodes people and preferences over more than
// kMaxPreferenceActivities activity names are RESOURCE_EXHAUSTED saying how
// to ask for less.
// Cost grows with the number of activities and (activity, person) pairs,
// not with stored frames. Unknown classroom: NOT_FOUND; reversed range and
// bad parameters: INVALID_ARGUMENT naming the field; store failures as the
// store reports them (UNAVAILABLE when the database is unreachable). Relabels
// and deletions are followed because every read sees the store as it is now.
// AnalyticsService calls it from a worker pool. Thread-safe.
//
// One child, one moment (docs/analytics.md): preferences, ratings and
// timelines count presences by default - a person (enrolled person, else an
// unknown face's track, else the sighting) at most once per (classroom,
// kPresenceBin of capture time) across cameras and frames, with the mean of
// its channel values - or every sighting with COUNTING_SIGHTINGS; the
// responses say which. People enrolled as adult or teacher are left out of
// RUBIGram nodes and of those counts unless the request's include_adults is
// set, and so are unknown faces whose age estimate is >= kAdultAgeYears.
#ifndef RUBI_SERVER_ANALYTICS_ENGINE_H_
#define RUBI_SERVER_ANALYTICS_ENGINE_H_

#include "absl/status/status.h"
#include "models/analytics/preferences.h"
#include "rubi/v1/analytics.pb.h"
#include "server/caller.h"
#include "server/store/store.h"

namespace rubi::server {

class AnalyticsEngine {
 public:
  static constexpr absl::Duration kPresenceBin = absl::Seconds(1);
  // `store_thumbnails` is privacy.store_thumbnails: whether sightings carry
  // thumbnails the child's page may show.
  explicit AnalyticsEngine(Store* store, bool store_thumbnails = false)
      : store_(store), store_thumbnails_(store_thumbnails) {}

  absl::Status GetRubiGram(const Caller& caller, const v1::GetRubiGramRequest& req,
                           v1::RubiGram* out);
  absl::Status GetActivityPreferences(const Caller& caller,
                                      const v1::GetActivityPreferencesRequest& req,
                                      v1::ActivityPreferences* out);
  absl::Status CompareWithRatings(const Caller& caller, const v1::CompareWithRatingsRequest& req,
                                  v1::RatingsComparison* out);
  absl::Status GetExpressionTimeline(const Caller& caller,
                                     const v1::GetExpressionTimelineRequest& req,
                                     v1::ExpressionTimeline* out);
  // One child's page (analytics.proto GetPersonSummary): the person's
  // classroom must be in the caller's scope (checked after the person is
  // read: PERMISSION_DENIED, as for a classroom). Reads the trials, the
  // presence aggregate, the class's expression counts and at most
  // kMaxSummarySightings of the child's sightings (Store::ExportPerson
  // pages). Faces only when `store_thumbnails`.
  absl::Status GetPersonSummary(const Caller& caller, const v1::GetPersonSummaryRequest& req,
                                v1::PersonSummary* out);

  // One sighting's stored thumbnail (analytics.proto GetFaceThumbnail);
  // FAILED_PRECONDITION without `store_thumbnails`.
  absl::Status GetFaceThumbnail(const Caller& caller, const v1::GetFaceThumbnailRequest& req,
                                v1::FaceThumbnail* out);

  static constexpr int kMaxSummarySightings = 20000;
  static constexpr uint32_t kMaxSummaryFaces = 20;

 private:
  // Ended, non-idle activities that count in the range (the analysed trials).
  absl::StatusOr<std::vector<analytics::Activity>> Trials(const std::string& classroom,
                                                          const analytics::TimeRange& range,
                                                          const std::string& name = "");
  absl::StatusOr<std::vector<analytics::TrialCounts>> Counts(const std::string& classroom,
                                                             const analytics::TimeRange& range,
                                                             double threshold,
                                                             const SightingFilter& filter);

  Store* store_;
  bool store_thumbnails_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_ANALYTICS_ENGINE_H_
