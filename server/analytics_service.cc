#include "server/analytics_service.h"

#include "server/offload.h"

namespace rubi::server {

grpc::ServerUnaryReactor* AnalyticsService::GetRubiGram(grpc::CallbackServerContext* context,
                                                        const v1::GetRubiGramRequest* request,
                                                        v1::RubiGram* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.Analytics/GetRubiGram");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kGetRubiGram,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->GetRubiGram(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* AnalyticsService::GetActivityPreferences(
    grpc::CallbackServerContext* context, const v1::GetActivityPreferencesRequest* request,
    v1::ActivityPreferences* response) {
  auto caller =
      auth_->Admit(*context, Audience::kTeacher, "rubi.v1.Analytics/GetActivityPreferences");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kGetActivityPreferences,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->GetActivityPreferences(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* AnalyticsService::CompareWithRatings(
    grpc::CallbackServerContext* context, const v1::CompareWithRatingsRequest* request,
    v1::RatingsComparison* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.Analytics/CompareWithRatings");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kCompareWithRatings,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->CompareWithRatings(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* AnalyticsService::GetExpressionTimeline(
    grpc::CallbackServerContext* context, const v1::GetExpressionTimelineRequest* request,
    v1::ExpressionTimeline* response) {
  auto caller =
      auth_->Admit(*context, Audience::kTeacher, "rubi.v1.Analytics/GetExpressionTimeline");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kGetExpressionTimeline,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->GetExpressionTimeline(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* AnalyticsService::GetPersonSummary(
    grpc::CallbackServerContext* context, const v1::GetPersonSummaryRequest* request,
    v1::PersonSummary* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.Analytics/GetPersonSummary");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kGetPersonSummary,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->GetPersonSummary(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* AnalyticsService::GetFaceThumbnail(
    grpc::CallbackServerContext* context, const v1::GetFaceThumbnailRequest* request,
    v1::FaceThumbnail* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.Analytics/GetFaceThumbnail");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  AnalyticsEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kGetFaceThumbnail,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->GetFaceThumbnail(caller, *request, response);
                      });
}

}  // namespace rubi::server
