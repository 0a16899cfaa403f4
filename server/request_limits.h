// CheckRequestLimits: the size limits of server/limits.h applied to any
// request message, by its descriptor, so every string and repeated field of
// every rubi.v1 request (and of the messages nested in it, including map
// entries and oneof members) is covered - also fields added later.
//
// Per field (FieldLimit finds the limit):
// - string fields: kMaxNameBytes for the name fields listed in
//   request_limits.cc (person, activity and judge names, ranked activity
//   names), kMaxIdBytes for every other string (ids, model and policy
//   names);
// - bytes fields (image data, raw pixels): no limit here; they are bounded
//   by grpc.max_message_bytes and faces.max_pixels (server/image_decode.h);
// - repeated fields and maps: the count limits of server/limits.h for the
//   fields listed in request_limits.cc, kMaxRepeatedDefault for any other.
// The first violation is INVALID_ARGUMENT naming the field by its path
// ("judges[3].ranks has 100 entries; the limit is 64", "name is 7340032
// bytes long; the limit is 200"). Cost: one pass over the set fields,
// O(1) per repeated scalar field. Thread-safe (no state).
#ifndef RUBI_SERVER_REQUEST_LIMITS_H_
#define RUBI_SERVER_REQUEST_LIMITS_H_

#include <cstdint>
#include <optional>

#include "absl/status/status.h"
#include "google/protobuf/message.h"

namespace rubi::server {

// Repeated fields without a limit of their own.
inline constexpr int kMaxRepeatedDefault = 1024;

absl::Status CheckRequestLimits(const google::protobuf::Message& request);

// The limit CheckRequestLimits applies to `field`: bytes for string fields,
// entries for repeated fields (a repeated string field has both: pass
// `count` to choose); nullopt when it has none (bytes fields, scalars).
std::optional<int64_t> FieldLimit(const google::protobuf::FieldDescriptor& field, bool count);

}  // namespace rubi::server

#endif  // RUBI_SERVER_REQUEST_LIMITS_H_
