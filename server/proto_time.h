// Conversions between the wire's time types (google.protobuf.Timestamp,
// rubi.v1.TimeRange) and absl / models/analytics, shared by the engines.
#ifndef RUBI_SERVER_PROTO_TIME_H_
#define RUBI_SERVER_PROTO_TIME_H_

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "google/protobuf/timestamp.pb.h"
#include "models/analytics/records.h"
#include "rubi/v1/classroom.pb.h"

namespace rubi::server {

absl::Time ToTime(const google::protobuf::Timestamp& ts);
void FromTime(absl::Time t, google::protobuf::Timestamp* ts);
// A missing bound is open. INVALID_ARGUMENT for a reversed range (the
// message names both bounds).
absl::StatusOr<analytics::TimeRange> ToRange(const v1::TimeRange& range);

}  // namespace rubi::server

#endif  // RUBI_SERVER_PROTO_TIME_H_
