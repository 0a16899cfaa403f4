// The sides of rubi-bench-faces (see bench_faces.cc for what is measured and how): Node's
// face-api run by tests/node/bench.mjs, and a real rubid exec'd and driven over gRPC; plus the
// sample statistics and the process helpers they share. Not thread-safe; one bench per process.
#ifndef RUBI_LOADTEST_BENCH_FACES_SIDES_H_
#define RUBI_LOADTEST_BENCH_FACES_SIDES_H_

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/rubi_client.h"

namespace rubi::bench_faces {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr int kMaxFaces = 3;
// The enrolled Yale subjects (their .noglasses image), also the people in the frames.
inline constexpr const char* kWho[] = {"subject02", "subject05", "subject09"};

double MsSince(Clock::time_point t0);
double Quantile(std::vector<double> v, double q);
double Median(const std::vector<double>& v);
double Mean(const std::vector<double>& v);

// Per-stage samples of one side for one face count.
struct Samples {
  std::vector<double> total, detect, landmarks, identity, expression, decode;
  double wall_ms = 0;  // streams: first write to last answer, summed over slices
  int frames = 0;      // streams: frames answered
  size_t faces = 0;    // faces found in the last frame
};

void PinTo(pid_t pid, int cpu);
// fork + exec, pinned to `cpu` (when >= 0), with OPENCV_FOR_THREADS_NUM=1 so OpenCV keeps to one
// thread; stdout/stderr go to `log` when given.
pid_t Spawn(const std::vector<std::string>& argv_in, int cpu, const std::string& log);
int WaitExit(pid_t pid);

// ---- (a) Node ----
struct NodeSide {
  std::string skip;  // non-empty: why Node is not measured
  fs::path dir;      // installed copy of tests/node
};
NodeSide InstallNode(const fs::path& repo, const fs::path& dir);
// One Node process over the frames <work>/frame{1,2,3}.rgb; appends to out[n-1]. False (with a
// message) on failure.
bool RunNode(const NodeSide& node, const fs::path& work, const std::string& faceapi, int input_size,
             int iterations, int cpu, std::vector<Samples>* out, std::string* backend);

// ---- (c) rubid ----
struct Rubid {
  std::string name;  // "file" | "memory"
  pid_t pid = -1;
  std::unique_ptr<client::RubiClient> client;
};
absl::Status StartRubid(const std::string& binary, const std::string& store, const fs::path& work,
                        const std::string& model_dir, const std::string& faceapi, int cpu,
                        Rubid* r);
absl::Status EnrollOnRubid(client::RubiClient& c, const fs::path& yale);
v1::Frame ToFrame(const cv::Mat& bgr);
absl::Status RunUnary(client::RubiClient& c, v1::Frame frame, int iterations, Samples* s);
absl::Status RunStream(client::RubiClient& c, v1::Frame frame, int frames, Samples* s);

}  // namespace rubi::bench_faces

#endif  // RUBI_LOADTEST_BENCH_FACES_SIDES_H_
