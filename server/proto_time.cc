#include "server/proto_time.h"

namespace rubi::server {

absl::Time ToTime(const google::protobuf::Timestamp& ts) {
  return absl::FromUnixSeconds(ts.seconds()) + absl::Nanoseconds(ts.nanos());
}

void FromTime(absl::Time t, google::protobuf::Timestamp* ts) {
  const int64_t s = absl::ToUnixSeconds(t);
  ts->set_seconds(s);
  ts->set_nanos(static_cast<int32_t>(absl::ToInt64Nanoseconds(t - absl::FromUnixSeconds(s))));
}

absl::StatusOr<analytics::TimeRange> ToRange(const v1::TimeRange& range) {
  analytics::TimeRange r;
  if (range.has_start_time()) r.from = ToTime(range.start_time());
  if (range.has_end_time()) r.to = ToTime(range.end_time());
  if (auto s = analytics::ValidateTimeRange(r); !s.ok()) return s;
  return r;
}

}  // namespace rubi::server
