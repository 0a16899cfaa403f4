// Handlers: the transport-independent body of every ActiveRecognition call.
// The unary reactors and the StreamEpisode reactor both call these, so a
// request is validated, translated (proto <-> rubi::aor) and applied the same
// way whichever way it arrived:
//
//   reactor (active_recognition_service.cc / episode_stream.cc)
//     -> Handlers::Observe (validate ids, enums, angle; translate)
//       -> EpisodeStore::Acquire (find + lock the episode)
//         -> aor::Episode::Observe (validate belief, fuse, choose next action)
//
// An ImageObservation is turned into a view belief first, on the calling
// thread (well under a millisecond for the 96 x 96 benchmark images): decoded
// by server/image_decode (pixel limit checked before decoding), its bbox
// checked against the image, then the model's ObservationModelRuntime
// (ModelRegistry::ImageModel); from there it follows the belief path.
//
// Errors are absl::Status with messages naming the field, value and limit;
// server/status.h turns them into grpc::Status. Thread-safe; never blocks.
#ifndef RUBI_SERVER_HANDLERS_H_
#define RUBI_SERVER_HANDLERS_H_

#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "rubi/v1/active_recognition.pb.h"
#include "server/clock.h"
#include "server/episode_store.h"
#include "server/metrics.h"
#include "server/model_registry.h"

namespace rubi::server {

inline constexpr uint32_t kDefaultTopK = 5;

class Handlers {
 public:
  Handlers(const ModelRegistry* models, EpisodeStore* store, Metrics* metrics, const Clock* clock,
           int default_max_steps, int64_t max_image_pixels = 4096 * 4096);

  // `binding` kStream marks the new episode as owned by the calling stream.
  // `owner`: the caller's client key (limits.episodes_per_client).
  absl::Status StartEpisode(const v1::StartEpisodeRequest& request, Access binding,
                            v1::StartEpisodeResponse* response, std::string_view owner = {});
  // `episode_id` is the request's (unary) or the stream's own episode.
  absl::Status Observe(const v1::ObserveRequest& request, std::string_view episode_id,
                       Access access, v1::ObserveResponse* response);
  absl::Status EndEpisode(std::string_view episode_id, Access access, EndReason reason,
                          v1::EndEpisodeResponse* response);
  absl::Status GetModelInfo(const v1::GetModelInfoRequest& request,
                            v1::GetModelInfoResponse* response);

 private:
  const ModelRegistry* models_;
  EpisodeStore* store_;
  Metrics* metrics_;
  const Clock* clock_;
  int default_max_steps_;
  int64_t max_image_pixels_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_HANDLERS_H_
