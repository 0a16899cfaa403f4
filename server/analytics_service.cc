#include "server/analytics_service.h"

#include "server/offload.h"

namespace rubi::server {

grpc::ServerUnaryReactor* AnalyticsService::GetRubiGram(grpc::CallbackServerContext* context,
                                                        const v1::GetRubiGramRequest* request,
                                                        v1::RubiGram* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher, "rubi.v1.Analytics/GetRubiGram")) {
    return r;
  }
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kGetRubiGram, [engine, request, response] {
    return engine->GetRubiGram(*request, response);
  });
}

grpc::ServerUnaryReactor* AnalyticsService::GetActivityPreferences(
    grpc::CallbackServerContext* context, const v1::GetActivityPreferencesRequest* request,
    v1::ActivityPreferences* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher,
                          "rubi.v1.Analytics/GetActivityPreferences")) {
    return r;
  }
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(
      context, pool_, metrics_, Method::kGetActivityPreferences,
      [engine, request, response] { return engine->GetActivityPreferences(*request, response); });
}

grpc::ServerUnaryReactor* AnalyticsService::CompareWithRatings(
    grpc::CallbackServerContext* context, const v1::CompareWithRatingsRequest* request,
    v1::RatingsComparison* response) {
  if (auto* r =
          DenyUnary(*auth_, context, Audience::kTeacher, "rubi.v1.Analytics/CompareWithRatings")) {
    return r;
  }
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(
      context, pool_, metrics_, Method::kCompareWithRatings,
      [engine, request, response] { return engine->CompareWithRatings(*request, response); });
}

grpc::ServerUnaryReactor* AnalyticsService::GetExpressionTimeline(
    grpc::CallbackServerContext* context, const v1::GetExpressionTimelineRequest* request,
    v1::ExpressionTimeline* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher,
                          "rubi.v1.Analytics/GetExpressionTimeline")) {
    return r;
  }
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(
      context, pool_, metrics_, Method::kGetExpressionTimeline,
      [engine, request, response] { return engine->GetExpressionTimeline(*request, response); });
}

}  // namespace rubi::server
