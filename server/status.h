// The one place where core errors (absl::Status) become wire errors
// (grpc::Status). absl::StatusCode and grpc::StatusCode share the numeric
// values of google.rpc.Code, so the mapping is a cast; keeping it here means a
// reader never wonders whether some handler maps codes differently.
#ifndef RUBI_SERVER_STATUS_H_
#define RUBI_SERVER_STATUS_H_

#include <string>

#include "absl/status/status.h"
#include "grpcpp/support/status.h"

namespace rubi::server {

inline grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

inline absl::Status FromGrpcStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

}  // namespace rubi::server

#endif  // RUBI_SERVER_STATUS_H_
