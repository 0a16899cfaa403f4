// rubi.v1.Analytics over rubid's SQLite store (analytics.proto;
// definitions in docs/analytics.md). Read-only.
//
// Contract: each call runs one or two aggregate queries under the store's
// mutex (activities overlapping the range; sightings GROUP BY activity and
// person, or activity with SUM(channel > threshold)) and hands the
// pre-aggregated result to models/analytics, so cost grows with the number
// of activities and (activity, person) pairs, not with stored frames.
// Unknown classroom: NOT_FOUND; reversed range and bad parameters:
// INVALID_ARGUMENT naming the field. Relabels are followed because every
// query reads sightings.person_id as it is now.
#ifndef RUBI_SERVER_ANALYTICS_SERVICE_H_
#define RUBI_SERVER_ANALYTICS_SERVICE_H_

#include "rubi/v1/analytics.grpc.pb.h"
#include "server/auth.h"
#include "server/face_store.h"

namespace rubi::server {

class AnalyticsService final : public v1::Analytics::Service {
 public:
  AnalyticsService(FaceStore* store, const Authenticator* auth) : store_(store), auth_(auth) {}

  grpc::Status GetRubiGram(grpc::ServerContext* ctx, const v1::GetRubiGramRequest* req,
                           v1::RubiGram* resp) override;
  grpc::Status GetActivityPreferences(grpc::ServerContext* ctx,
                                      const v1::GetActivityPreferencesRequest* req,
                                      v1::ActivityPreferences* resp) override;
  grpc::Status CompareWithRatings(grpc::ServerContext* ctx,
                                  const v1::CompareWithRatingsRequest* req,
                                  v1::RatingsComparison* resp) override;
  grpc::Status GetExpressionTimeline(grpc::ServerContext* ctx,
                                     const v1::GetExpressionTimelineRequest* req,
                                     v1::ExpressionTimeline* resp) override;

 private:
  FaceStore* store_;
  const Authenticator* auth_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_ANALYTICS_SERVICE_H_
