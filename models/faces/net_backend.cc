// NetBackend names, input checks and the dispatch of CompileNet (net_backend.h).
#include "models/faces/net_backend.h"

#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace rubi::faces {

std::string_view NetBackendName(NetBackend b) {
  return b == NetBackend::kXnnpack ? "xnnpack" : "opencv";
}

absl::StatusOr<NetBackend> ParseNetBackend(std::string_view name) {
  if (name == "xnnpack") return NetBackend::kXnnpack;
  if (name == "opencv") return NetBackend::kOpenCv;
  return absl::InvalidArgumentError(absl::StrCat("unknown network backend '", std::string(name),
                                                 "'; expected xnnpack or opencv"));
}

namespace internal {

absl::Status CheckNetInput(const Op& input, const cv::Mat& rgb) {
  if (rgb.type() != CV_32FC3 || rgb.rows != input.h || rgb.cols != input.w) {
    return absl::InvalidArgumentError(absl::StrCat("input must be ", input.w, "x", input.h,
                                                   " CV_32FC3 RGB; got ", rgb.cols, "x", rgb.rows,
                                                   " of OpenCV type ", rgb.type()));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<CompiledNet>> CompileNet(const NetDef& def,
                                                        const std::vector<Node>& outputs,
                                                        NetBackend backend) {
  if (def.ops.empty() || def.ops[0].kind != OpKind::kInput || def.ops[0].c != 3) {
    return absl::InvalidArgumentError("a network must start with a 3-channel input");
  }
  for (const Node& n : outputs) {
    if (n.id <= 0 || n.id >= static_cast<int>(def.ops.size())) {
      return absl::InvalidArgumentError(absl::StrCat("output op ", n.id, " is not in the network"));
    }
  }
  return backend == NetBackend::kXnnpack ? CompileXnnpack(def, outputs)
                                         : CompileOpenCv(def, outputs);
}

}  // namespace internal
}  // namespace rubi::faces
