// AnalyticsService: rubi.v1.Analytics (analytics.proto) on gRPC's callback
// API, teacher-facing. Authorizes, then runs the body
// (server/analytics_engine.h) on the store's worker pool and records
// rubi_rpc_* for every call.
#ifndef RUBI_SERVER_ANALYTICS_SERVICE_H_
#define RUBI_SERVER_ANALYTICS_SERVICE_H_

#include "rubi/v1/analytics.grpc.pb.h"
#include "server/analytics_engine.h"
#include "server/auth.h"
#include "server/metrics.h"
#include "server/worker_pool.h"

namespace rubi::server {

class AnalyticsService final : public v1::Analytics::CallbackService {
 public:
  AnalyticsService(AnalyticsEngine* engine, WorkerPool* pool, Metrics* metrics,
                   const Authenticator* auth)
      : engine_(engine), pool_(pool), metrics_(metrics), auth_(auth) {}

  grpc::ServerUnaryReactor* GetRubiGram(grpc::CallbackServerContext* context,
                                        const v1::GetRubiGramRequest* request,
                                        v1::RubiGram* response) override;
  grpc::ServerUnaryReactor* GetActivityPreferences(grpc::CallbackServerContext* context,
                                                   const v1::GetActivityPreferencesRequest* request,
                                                   v1::ActivityPreferences* response) override;
  grpc::ServerUnaryReactor* CompareWithRatings(grpc::CallbackServerContext* context,
                                               const v1::CompareWithRatingsRequest* request,
                                               v1::RatingsComparison* response) override;
  grpc::ServerUnaryReactor* GetExpressionTimeline(grpc::CallbackServerContext* context,
                                                  const v1::GetExpressionTimelineRequest* request,
                                                  v1::ExpressionTimeline* response) override;
  grpc::ServerUnaryReactor* GetPersonSummary(grpc::CallbackServerContext* context,
                                             const v1::GetPersonSummaryRequest* request,
                                             v1::PersonSummary* response) override;
  grpc::ServerUnaryReactor* GetFaceThumbnail(grpc::CallbackServerContext* context,
                                             const v1::GetFaceThumbnailRequest* request,
                                             v1::FaceThumbnail* response) override;

 private:
  AnalyticsEngine* engine_;
  WorkerPool* pool_;
  Metrics* metrics_;
  const Authenticator* auth_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_ANALYTICS_SERVICE_H_
