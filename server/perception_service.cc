#include "server/perception_service.h"

#include "server/client_limits.h"
#include "server/offload.h"
#include "server/perception_stream.h"
#include "server/status.h"

namespace rubi::server {

grpc::ServerUnaryReactor* PerceptionService::AnalyzeFrame(grpc::CallbackServerContext* context,
                                                          const v1::Frame* request,
                                                          v1::FrameAnalysis* response) {
  auto caller = auth_->Admit(*context, Audience::kRobot, "rubi.v1.Perception/AnalyzeFrame");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  if (absl::Status denied = CheckFrameScope(*caller, *request); !denied.ok()) {
    metrics_->RecordRpc(Method::kAnalyzeFrame, ToGrpcStatus(denied).error_code(),
                        absl::ZeroDuration());
    return FinishDenied(context, denied);
  }
  // Analysed on the pool (fairly across clients, at most limits.frame_queue
  // waiting); answered from the store's committer once the sightings are
  // durable, so the pool thread never waits for the fsync. A frame whose
  // call is cancelled or past its deadline is not analysed, or not stored.
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time started = absl::Now();
  FaceEngine* engine = engine_;
  Metrics* metrics = metrics_;
  auto finish = [metrics, reactor, started, response](absl::Status s) {
    if (!s.ok()) response->Clear();
    grpc::Status status = ToGrpcStatus(s);
    metrics->RecordRpc(Method::kAnalyzeFrame, status.error_code(), absl::Now() - started);
    reactor->Finish(status);
  };
  FrameCall call = FrameCallOf(context);
  const bool queued =
      pool_->TrySubmit(ClientKeyOf(*caller, auth_->enabled(), *context),
                       [engine, request, response, finish, call = std::move(call)] {
                         engine->AnalyzeFrameAsync(*request, response, finish, call);
                       });
  if (!queued) {
    metrics_->FrameShed();
    finish(FrameQueueFull(*pool_));
  }
  return reactor;
}

grpc::ServerBidiReactor<v1::Frame, v1::FrameAnalysis>* PerceptionService::StreamFrames(
    grpc::CallbackServerContext* context) {
  auto caller = auth_->Admit(*context, Audience::kRobot, "rubi.v1.Perception/StreamFrames");
  if (!caller.ok()) return new RejectedBidiReactor<v1::Frame, v1::FrameAnalysis>(caller.status());
  auto env = OpenStream(streams_, ClientKeyOf(*caller, auth_->enabled(), *context), metrics_);
  if (!env.ok()) {
    metrics_->RecordRpc(Method::kStreamFrames, ToGrpcStatus(env.status()).error_code(),
                        absl::ZeroDuration());
    return new RejectedBidiReactor<v1::Frame, v1::FrameAnalysis>(env.status());
  }
  return new FrameStreamReactor(engine_, pool_, metrics_, default_policy_, *std::move(caller),
                                context, *std::move(env));
}

grpc::ServerUnaryReactor* PeopleService::EnrollPerson(grpc::CallbackServerContext* context,
                                                      const v1::EnrollPersonRequest* request,
                                                      v1::Person* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.People/EnrollPerson");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kEnrollPerson,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->EnrollPerson(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* PeopleService::AddImages(grpc::CallbackServerContext* context,
                                                   const v1::AddImagesRequest* request,
                                                   v1::Person* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.People/AddImages");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kAddImages,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->AddImages(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* PeopleService::ListPeople(grpc::CallbackServerContext* context,
                                                    const v1::ListPeopleRequest* request,
                                                    v1::ListPeopleResponse* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.People/ListPeople");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kListPeople,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->ListPeople(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* PeopleService::DeletePerson(grpc::CallbackServerContext* context,
                                                      const v1::DeletePersonRequest* request,
                                                      v1::DeletePersonResponse* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.People/DeletePerson");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kDeletePerson,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->DeletePerson(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* PeopleService::Relabel(grpc::CallbackServerContext* context,
                                                 const v1::RelabelRequest* request,
                                                 v1::RelabelResponse* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.People/Relabel");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kRelabel,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->Relabel(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* PeopleService::ListUnknownClusters(
    grpc::CallbackServerContext* context, const v1::ListUnknownClustersRequest* request,
    v1::ListUnknownClustersResponse* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.People/ListUnknownClusters");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kListUnknownClusters,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->ListUnknownClusters(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* PeopleService::LabelCluster(grpc::CallbackServerContext* context,
                                                      const v1::LabelClusterRequest* request,
                                                      v1::LabelClusterResponse* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.People/LabelCluster");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kLabelCluster,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->LabelCluster(caller, *request, response);
                      });
}

}  // namespace rubi::server
