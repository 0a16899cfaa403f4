#include "server/perception_service.h"

#include "server/offload.h"
#include "server/perception_stream.h"
#include "server/status.h"

namespace rubi::server {

grpc::ServerUnaryReactor* PerceptionService::AnalyzeFrame(grpc::CallbackServerContext* context,
                                                          const v1::Frame* request,
                                                          v1::FrameAnalysis* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kRobot, "rubi.v1.Perception/AnalyzeFrame"))
    return r;
  // Analysed on the pool; answered from the store's committer once the
  // sightings are durable, so the pool thread never waits for the fsync.
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time started = absl::Now();
  FaceEngine* engine = engine_;
  Metrics* metrics = metrics_;
  pool_->Submit([engine, metrics, reactor, started, request, response] {
    engine->AnalyzeFrameAsync(
        *request, response, [metrics, reactor, started, response](absl::Status s) {
          if (!s.ok()) response->Clear();
          grpc::Status status = ToGrpcStatus(s);
          metrics->RecordRpc(Method::kAnalyzeFrame, status.error_code(), absl::Now() - started);
          reactor->Finish(status);
        });
  });
  return reactor;
}

grpc::ServerBidiReactor<v1::Frame, v1::FrameAnalysis>* PerceptionService::StreamFrames(
    grpc::CallbackServerContext* context) {
  if (auto* r = DenyBidi<v1::Frame, v1::FrameAnalysis>(*auth_, context, Audience::kRobot,
                                                       "rubi.v1.Perception/StreamFrames")) {
    return r;
  }
  return new FrameStreamReactor(engine_, pool_, metrics_, default_policy_);
}

grpc::ServerUnaryReactor* PeopleService::EnrollPerson(grpc::CallbackServerContext* context,
                                                      const v1::EnrollPersonRequest* request,
                                                      v1::Person* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher, "rubi.v1.People/EnrollPerson"))
    return r;
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kEnrollPerson, [engine, request, response] {
    return engine->EnrollPerson(*request, response);
  });
}

grpc::ServerUnaryReactor* PeopleService::AddImages(grpc::CallbackServerContext* context,
                                                   const v1::AddImagesRequest* request,
                                                   v1::Person* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher, "rubi.v1.People/AddImages"))
    return r;
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kAddImages, [engine, request, response] {
    return engine->AddImages(*request, response);
  });
}

grpc::ServerUnaryReactor* PeopleService::ListPeople(grpc::CallbackServerContext* context,
                                                    const v1::ListPeopleRequest* request,
                                                    v1::ListPeopleResponse* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher, "rubi.v1.People/ListPeople"))
    return r;
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kListPeople, [engine, request, response] {
    return engine->ListPeople(*request, response);
  });
}

grpc::ServerUnaryReactor* PeopleService::DeletePerson(grpc::CallbackServerContext* context,
                                                      const v1::DeletePersonRequest* request,
                                                      v1::DeletePersonResponse* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher, "rubi.v1.People/DeletePerson"))
    return r;
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kDeletePerson, [engine, request, response] {
    return engine->DeletePerson(*request, response);
  });
}

grpc::ServerUnaryReactor* PeopleService::Relabel(grpc::CallbackServerContext* context,
                                                 const v1::RelabelRequest* request,
                                                 v1::RelabelResponse* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher, "rubi.v1.People/Relabel")) return r;
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kRelabel,
                      [engine, request, response] { return engine->Relabel(*request, response); });
}

grpc::ServerUnaryReactor* PeopleService::ListUnknownClusters(
    grpc::CallbackServerContext* context, const v1::ListUnknownClustersRequest* request,
    v1::ListUnknownClustersResponse* response) {
  if (auto* r =
          DenyUnary(*auth_, context, Audience::kTeacher, "rubi.v1.People/ListUnknownClusters"))
    return r;
  FaceEngine* engine = engine_;
  return OffloadUnary(
      context, pool_, metrics_, Method::kListUnknownClusters,
      [engine, request, response] { return engine->ListUnknownClusters(*request, response); });
}

grpc::ServerUnaryReactor* PeopleService::LabelCluster(grpc::CallbackServerContext* context,
                                                      const v1::LabelClusterRequest* request,
                                                      v1::LabelClusterResponse* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kTeacher, "rubi.v1.People/LabelCluster"))
    return r;
  FaceEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kLabelCluster, [engine, request, response] {
    return engine->LabelCluster(*request, response);
  });
}

}  // namespace rubi::server
