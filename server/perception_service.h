// PerceptionService and PeopleService: rubi.v1.Perception and rubi.v1.People
// on gRPC's callback API. Every call that may take more than microseconds
// (frame analysis, enrolment, store writes) is handed to the WorkerPool and
// finished from there, so gRPC's callback threads never block. StreamFrames
// gets one FrameStreamReactor per stream (server/perception_stream.h). The
// bodies live in server/face_engine.h; this layer times calls, records
// rubi_rpc_* metrics and maps statuses (server/status.h). Credentials
// (server/auth.h) are checked first: Perception is robot-facing, People
// teacher-facing.
#ifndef RUBI_SERVER_PERCEPTION_SERVICE_H_
#define RUBI_SERVER_PERCEPTION_SERVICE_H_

#include "rubi/v1/people.grpc.pb.h"
#include "rubi/v1/perception.grpc.pb.h"
#include "server/auth.h"
#include "server/face_engine.h"
#include "server/metrics.h"
#include "server/stream_registry.h"
#include "server/worker_pool.h"

namespace rubi::server {

class PerceptionService final : public v1::Perception::CallbackService {
 public:
  // `streams`: the per-client stream cap and idle sweep StreamFrames
  // streams get (server/stream_registry.h); default: neither.
  PerceptionService(FaceEngine* engine, WorkerPool* pool, Metrics* metrics,
                    v1::DropPolicy default_policy, const Authenticator* auth,
                    StreamEnv streams = {})
      : engine_(engine),
        pool_(pool),
        metrics_(metrics),
        default_policy_(default_policy),
        auth_(auth),
        streams_(std::move(streams)) {}

  grpc::ServerUnaryReactor* AnalyzeFrame(grpc::CallbackServerContext* context,
                                         const v1::Frame* request,
                                         v1::FrameAnalysis* response) override;
  grpc::ServerBidiReactor<v1::Frame, v1::FrameAnalysis>* StreamFrames(
      grpc::CallbackServerContext* context) override;

 private:
  FaceEngine* engine_;
  WorkerPool* pool_;
  Metrics* metrics_;
  v1::DropPolicy default_policy_;
  const Authenticator* auth_;
  const StreamEnv streams_;
};

class PeopleService final : public v1::People::CallbackService {
 public:
  PeopleService(FaceEngine* engine, WorkerPool* pool, Metrics* metrics, const Authenticator* auth)
      : engine_(engine), pool_(pool), metrics_(metrics), auth_(auth) {}

  grpc::ServerUnaryReactor* EnrollPerson(grpc::CallbackServerContext* context,
                                         const v1::EnrollPersonRequest* request,
                                         v1::Person* response) override;
  grpc::ServerUnaryReactor* AddImages(grpc::CallbackServerContext* context,
                                      const v1::AddImagesRequest* request,
                                      v1::Person* response) override;
  grpc::ServerUnaryReactor* ListPeople(grpc::CallbackServerContext* context,
                                       const v1::ListPeopleRequest* request,
                                       v1::ListPeopleResponse* response) override;
  grpc::ServerUnaryReactor* DeletePerson(grpc::CallbackServerContext* context,
                                         const v1::DeletePersonRequest* request,
                                         v1::DeletePersonResponse* response) override;
  grpc::ServerUnaryReactor* Relabel(grpc::CallbackServerContext* context,
                                    const v1::RelabelRequest* request,
                                    v1::RelabelResponse* response) override;
  grpc::ServerUnaryReactor* ListUnknownClusters(grpc::CallbackServerContext* context,
                                                const v1::ListUnknownClustersRequest* request,
                                                v1::ListUnknownClustersResponse* response) override;
  grpc::ServerUnaryReactor* LabelCluster(grpc::CallbackServerContext* context,
                                         const v1::LabelClusterRequest* request,
                                         v1::LabelClusterResponse* response) override;

 private:
  FaceEngine* engine_;
  WorkerPool* pool_;
  Metrics* metrics_;
  const Authenticator* auth_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_PERCEPTION_SERVICE_H_
