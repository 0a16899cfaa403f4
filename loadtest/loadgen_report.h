// rubi-loadgen's report: per RPC kind what was sent and how it went, the
// generator's own lateness, and rubid's view from its /metrics endpoint;
// rendered as a table for people and JSON for scripts, plus the error-ratio
// gate that CI and soak scripts exit on.
//
// Counting: `sent` calls (stream frames written) end as exactly one of ok,
// an error (by gRPC status code name; a frame answered with
// FrameAnalysis.error counts under that code), or - frames only - dropped
// (replaced in rubid's one-frame queue, DROP_OLDEST). `skipped` arrivals
// were never sent because --max-in-flight calls were already outstanding.
// Error ratio = (errors + skipped) / (sent + skipped) over all kinds: a
// server too slow to answer at all must not pass the gate. Latency runs from
// the scheduled send time, service time from the actual send.
#ifndef RUBI_LOADTEST_LOADGEN_REPORT_H_
#define RUBI_LOADTEST_LOADGEN_REPORT_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "loadtest/loadgen_histogram.h"
#include "nlohmann/json.hpp"

namespace rubi::loadgen {

struct KindStats {
  std::string kind;  // the RPC name, e.g. "Observe"
  uint64_t sent = 0, ok = 0, dropped = 0, skipped = 0;
  std::map<std::string, uint64_t> errors;  // gRPC code name -> count
  LatencyHistogram latency_ns;             // from the scheduled send time
  LatencyHistogram service_ns;             // from the actual send

  uint64_t error_count() const;
};

// Deltas of rubid's own series over the run (docs/configuration.md, /metrics).
struct ServerView {
  bool scraped = false;
  std::string error;  // why not, when a metrics target was given
  // rubi_rpc_requests_total: method -> code -> finished RPCs.
  std::map<std::string, std::map<std::string, double>> requests;
  // rubi_rpc_duration_seconds: method -> mean handler time, ms.
  std::map<std::string, double> mean_handler_ms;
  // Other counters worth a look (frames dropped, auth denials), series -> delta.
  std::map<std::string, double> counters;
};

struct Report {
  std::string target;
  double duration_s = 0;  // scheduled traffic window
  double drain_s = 0;     // from the window's end until the last call finished
  std::string arrivals;
  std::string frames_source;  // where the frames came from, or "" with no robots
  std::vector<KindStats> kinds;
  LatencyHistogram lag_ns;  // how late the generator fired arrivals (its own health)
  std::vector<std::string> notes;
  ServerView server;
  double load_average_1m = -1;  // /proc/loadavg at the end, -1 unknown

  uint64_t total_sent() const;
  uint64_t total_errors() const;  // errors + skipped
  double ErrorRatio() const;
  const KindStats* Find(const std::string& kind) const;
};

bool GatePasses(const Report& report, double max_error_ratio);
std::string FormatTable(const Report& report, double max_error_ratio);
nlohmann::json ToJson(const Report& report, double max_error_ratio);

// Prometheus text format -> series ("name{labels}" as written) -> value.
std::map<std::string, double> ParseMetricsText(const std::string& text);
// Fills `view` from two scrapes.
void DiffMetrics(const std::map<std::string, double>& before,
                 const std::map<std::string, double>& after, ServerView* view);
// GET http://host:port/metrics (loopback or not is the caller's check).
absl::StatusOr<std::string> ScrapeMetrics(const std::string& host_port, int timeout_ms);

}  // namespace rubi::loadgen

#endif  // RUBI_LOADTEST_LOADGEN_REPORT_H_
