#include "loadtest/loadgen_report.h"

#include <netdb.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <cstdlib>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"

namespace rubi::loadgen {
namespace {

double Ms(int64_t ns) { return static_cast<double>(ns) / 1e6; }

nlohmann::json HistJson(const LatencyHistogram& h) {
  return {{"count", h.count()},
          {"mean", Ms(static_cast<int64_t>(h.mean()))},
          {"p50", Ms(h.Percentile(0.50))},
          {"p90", Ms(h.Percentile(0.90))},
          {"p99", Ms(h.Percentile(0.99))},
          {"p99_9", Ms(h.Percentile(0.999))},
          {"max", Ms(h.max())}};
}

// Value of label `key` in a series name `name{a="x",b="y"}`, "" when absent.
std::string Label(const std::string& series, const std::string& key) {
  const std::string needle = key + "=\"";
  size_t at = series.find(needle);
  while (at != std::string::npos && at > 0 && series[at - 1] != '{' && series[at - 1] != ',') {
    at = series.find(needle, at + 1);
  }
  if (at == std::string::npos) return "";
  const size_t from = at + needle.size();
  const size_t to = series.find('"', from);
  return to == std::string::npos ? "" : series.substr(from, to - from);
}

std::string BaseName(const std::string& series) { return series.substr(0, series.find('{')); }

}  // namespace

uint64_t KindStats::error_count() const {
  uint64_t n = 0;
  for (const auto& [code, count] : errors) n += count;
  return n;
}

uint64_t Report::total_sent() const {
  uint64_t n = 0;
  for (const auto& k : kinds) n += k.sent;
  return n;
}

uint64_t Report::total_errors() const {
  uint64_t n = 0;
  for (const auto& k : kinds) n += k.error_count() + k.skipped;
  return n;
}

double Report::ErrorRatio() const {
  uint64_t skipped = 0;
  for (const auto& k : kinds) skipped += k.skipped;
  const uint64_t attempts = total_sent() + skipped;
  return attempts == 0 ? 0.0 : static_cast<double>(total_errors()) / static_cast<double>(attempts);
}

const KindStats* Report::Find(const std::string& kind) const {
  for (const auto& k : kinds) {
    if (k.kind == kind) return &k;
  }
  return nullptr;
}

bool GatePasses(const Report& report, double max_error_ratio) {
  // A run that sent nothing proves nothing.
  return report.total_sent() > 0 && report.ErrorRatio() <= max_error_ratio;
}

std::string FormatTable(const Report& r, double max_error_ratio) {
  std::ostringstream out;
  out << absl::StrFormat("rubi-loadgen -> %s: %.1f s of %s arrivals, drained in %.2f s\n", r.target,
                         r.duration_s, r.arrivals, r.drain_s);
  if (!r.frames_source.empty()) out << "frames: " << r.frames_source << "\n";
  out << "\nlatency from the scheduled send time (ms); service = from the actual send (ms)\n";
  out << absl::StrFormat("%-22s %7s %7s %6s %7s %7s %8s %8s %8s %8s %8s %8s | %8s %8s\n", "kind",
                         "sent", "ok", "errors", "dropped", "skipped", "rate/s", "p50", "p90",
                         "p99", "p99.9", "max", "svc p50", "svc p99");
  for (const auto& k : r.kinds) {
    const auto& h = k.latency_ns;
    out << absl::StrFormat(
        "%-22s %7d %7d %6d %7d %7d %8.1f %8.2f %8.2f %8.2f %8.2f %8.2f | %8.2f %8.2f\n", k.kind,
        k.sent, k.ok, k.error_count(), k.dropped, k.skipped,
        r.duration_s > 0 ? static_cast<double>(k.sent) / r.duration_s : 0.0, Ms(h.Percentile(0.5)),
        Ms(h.Percentile(0.9)), Ms(h.Percentile(0.99)), Ms(h.Percentile(0.999)), Ms(h.max()),
        Ms(k.service_ns.Percentile(0.5)), Ms(k.service_ns.Percentile(0.99)));
  }
  for (const auto& k : r.kinds) {
    if (k.errors.empty()) continue;
    out << "errors " << k.kind << ":";
    for (const auto& [code, n] : k.errors) out << " " << code << "=" << n;
    out << "\n";
  }
  out << absl::StrFormat(
      "generator lag (fire time - scheduled time): p50 %.3f ms, p99 %.3f ms, max %.3f ms\n",
      Ms(r.lag_ns.Percentile(0.5)), Ms(r.lag_ns.Percentile(0.99)), Ms(r.lag_ns.max()));
  if (r.server.scraped) {
    out << "\nrubid /metrics over the run (rubi_rpc_requests_total delta, mean handler ms):\n";
    for (const auto& [method, codes] : r.server.requests) {
      out << absl::StrFormat("  %-16s", method);
      for (const auto& [code, n] : codes) out << absl::StrFormat(" %s=%.0f", code, n);
      auto it = r.server.mean_handler_ms.find(method);
      if (it != r.server.mean_handler_ms.end())
        out << absl::StrFormat("  mean %.2f ms", it->second);
      out << "\n";
    }
    for (const auto& [series, n] : r.server.counters) {
      out << absl::StrFormat("  %s %+.0f\n", series, n);
    }
  } else if (!r.server.error.empty()) {
    out << "\nrubid /metrics: " << r.server.error << "\n";
  }
  for (const auto& note : r.notes) out << "note: " << note << "\n";
  if (r.load_average_1m >= 0) {
    out << absl::StrFormat("load average (1 min) at the end: %.2f\n", r.load_average_1m);
  }
  out << absl::StrFormat("error ratio %.4f (max %.4f): %s\n", r.ErrorRatio(), max_error_ratio,
                         GatePasses(r, max_error_ratio) ? "PASS" : "FAIL");
  return out.str();
}

nlohmann::json ToJson(const Report& r, double max_error_ratio) {
  nlohmann::json kinds = nlohmann::json::array();
  uint64_t ok = 0;
  for (const auto& k : r.kinds) {
    ok += k.ok;
    kinds.push_back(
        {{"kind", k.kind},
         {"sent", k.sent},
         {"ok", k.ok},
         {"dropped", k.dropped},
         {"skipped", k.skipped},
         {"errors", k.errors},
         {"rate_per_s", r.duration_s > 0 ? static_cast<double>(k.sent) / r.duration_s : 0.0},
         {"ok_per_s", r.duration_s > 0 ? static_cast<double>(k.ok) / r.duration_s : 0.0},
         {"latency_ms", HistJson(k.latency_ns)},
         {"service_ms", HistJson(k.service_ns)}});
  }
  nlohmann::json server = {{"scraped", r.server.scraped},
                           {"requests", r.server.requests},
                           {"mean_handler_ms", r.server.mean_handler_ms},
                           {"counters", r.server.counters}};
  if (!r.server.error.empty()) server["error"] = r.server.error;
  return {
      {"target", r.target},
      {"duration_s", r.duration_s},
      {"drain_s", r.drain_s},
      {"arrivals", r.arrivals},
      {"frames_source", r.frames_source},
      {"kinds", kinds},
      {"totals",
       {{"sent", r.total_sent()},
        {"ok", ok},
        {"errors", r.total_errors()},
        {"error_ratio", r.ErrorRatio()}}},
      {"generator_lag_ms", HistJson(r.lag_ns)},
      {"server", server},
      {"notes", r.notes},
      {"load_average_1m", r.load_average_1m},
      {"gate", {{"max_error_ratio", max_error_ratio}, {"passed", GatePasses(r, max_error_ratio)}}}};
}

std::map<std::string, double> ParseMetricsText(const std::string& text) {
  std::map<std::string, double> out;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    if (line.empty() || line[0] == '#') continue;
    // The value follows the last space outside the labels (label values may hold spaces).
    const size_t close = line.rfind('}');
    const size_t space = line.find(' ', close == absl::string_view::npos ? 0 : close);
    if (space == absl::string_view::npos) continue;
    double value = 0;
    absl::string_view rest = line.substr(space + 1);
    rest = rest.substr(0, rest.find(' '));  // drop an optional timestamp
    if (!absl::SimpleAtod(rest, &value)) continue;
    out[std::string(line.substr(0, space))] = value;
  }
  return out;
}

void DiffMetrics(const std::map<std::string, double>& before,
                 const std::map<std::string, double>& after, ServerView* view) {
  std::map<std::string, double> sums, counts;
  for (const auto& [series, value] : after) {
    auto it = before.find(series);
    const double delta = value - (it == before.end() ? 0.0 : it->second);
    const std::string base = BaseName(series);
    if (base == "rubi_rpc_requests_total") {
      if (delta != 0) view->requests[Label(series, "method")][Label(series, "code")] = delta;
    } else if (base == "rubi_rpc_duration_seconds_sum") {
      sums[Label(series, "method")] = delta;
    } else if (base == "rubi_rpc_duration_seconds_count") {
      counts[Label(series, "method")] = delta;
    } else if ((base == "rubi_stream_frames_dropped_total" || base == "rubi_auth_denied_total" ||
                base == "rubi_frames_total" || base == "rubi_episodes_started_total") &&
               delta != 0) {
      view->counters[series] = delta;
    }
  }
  for (const auto& [method, n] : counts) {
    if (n > 0) view->mean_handler_ms[method] = 1000.0 * sums[method] / n;
  }
  view->scraped = true;
}

absl::StatusOr<std::string> ScrapeMetrics(const std::string& host_port, int timeout_ms) {
  std::string host = host_port, port;
  if (const size_t colon = host_port.rfind(':'); colon != std::string::npos) {
    host = host_port.substr(0, colon);
    port = host_port.substr(colon + 1);
  }
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  if (host.empty() || port.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--metrics ", host_port, " is not HOST:PORT (e.g. 127.0.0.1:9464)"));
  }
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  if (getaddrinfo(host.c_str(), port.c_str(), &hints, &found) != 0 || found == nullptr) {
    return absl::UnavailableError(absl::StrCat("cannot resolve --metrics ", host_port));
  }
  const int fd = socket(found->ai_family, SOCK_STREAM, 0);
  timeval tv{timeout_ms / 1000, (timeout_ms % 1000) * 1000};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  const bool connected = connect(fd, found->ai_addr, found->ai_addrlen) == 0;
  freeaddrinfo(found);
  if (!connected) {
    close(fd);
    return absl::UnavailableError(absl::StrCat("cannot connect to rubid's /metrics at ", host_port,
                                               " (metrics_listen in its config)"));
  }
  const std::string request =
      absl::StrCat("GET /metrics HTTP/1.0\r\nHost: ", host_port, "\r\n\r\n");
  std::string response;
  if (write(fd, request.data(), request.size()) == static_cast<ssize_t>(request.size())) {
    char buf[8192];
    ssize_t n;
    while ((n = read(fd, buf, sizeof(buf))) > 0) response.append(buf, static_cast<size_t>(n));
  }
  close(fd);
  const size_t body = response.find("\r\n\r\n");
  if (response.rfind("HTTP/1.", 0) != 0 || response.find(" 200 ") > response.find("\r\n") ||
      body == std::string::npos) {
    return absl::UnavailableError(
        absl::StrCat("GET http://", host_port, "/metrics did not answer 200 OK"));
  }
  return response.substr(body + 4);
}

}  // namespace rubi::loadgen
