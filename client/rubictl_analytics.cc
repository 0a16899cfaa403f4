#include "client/rubictl_analytics.h"

#include <cstdio>
#include <fstream>
#include <map>
#include <vector>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/time.h"
#include "nlohmann/json.hpp"
#include "rubi/v1/analytics.grpc.pb.h"

namespace rubi::client {
namespace {

using Row = std::vector<std::string>;

// A table: printed with aligned columns, optionally also written as CSV.
struct Table {
  Row header;
  std::vector<Row> rows;
};

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

int Emit(const Table& t, const std::string& csv) {
  std::vector<size_t> width(t.header.size(), 0);
  auto widen = [&](const Row& r) {
    for (size_t i = 0; i < r.size() && i < width.size(); ++i)
      width[i] = std::max(width[i], r[i].size());
  };
  widen(t.header);
  for (const Row& r : t.rows) widen(r);
  auto print = [&](const Row& r) {
    std::string line;
    for (size_t i = 0; i < r.size(); ++i) {
      line += absl::StrFormat("%-*s", static_cast<int>(width[i]) + 2, r[i]);
    }
    while (!line.empty() && line.back() == ' ') line.pop_back();
    std::printf("%s\n", line.c_str());
  };
  print(t.header);
  for (const Row& r : t.rows) print(r);
  if (csv.empty()) return 0;
  std::ofstream out(csv);
  auto write = [&](const Row& r) {
    std::vector<std::string> f;
    for (const auto& s : r) f.push_back(CsvField(s));
    out << absl::StrJoin(f, ",") << "\n";
  };
  write(t.header);
  for (const Row& r : t.rows) write(r);
  if (!out) {
    std::fprintf(stderr, "rubictl: cannot write %s\n", csv.c_str());
    return 2;
  }
  return 0;
}

std::string F(double v, int digits = 4) { return absl::StrFormat("%.*f", digits, v); }

bool ParseTime(const std::string& text, const char* flag, google::protobuf::Timestamp* ts) {
  absl::Time t;
  std::string err;
  if (!absl::ParseTime(absl::RFC3339_full, text, &t, &err)) {
    std::fprintf(stderr, "rubictl: %s '%s' is not an RFC 3339 time: %s\n", flag, text.c_str(),
                 err.c_str());
    return false;
  }
  const int64_t s = absl::ToUnixSeconds(t);
  ts->set_seconds(s);
  ts->set_nanos(static_cast<int32_t>(absl::ToInt64Nanoseconds(t - absl::FromUnixSeconds(s))));
  return true;
}

bool Range(const AnalyticsArgs& a, v1::TimeRange* r) {
  // mutable_*() would set an unset (open) bound, so only touch given ones.
  if (!a.from.empty() && !ParseTime(a.from, "--from", r->mutable_start_time())) return false;
  if (!a.to.empty() && !ParseTime(a.to, "--to", r->mutable_end_time())) return false;
  return true;
}

constexpr const char* kChannels[] = {"",    "anger",   "disgust",  "fear",
                                     "joy", "sadness", "surprise", "neutral"};

v1::ExpressionChannel Channel(const std::string& name) {
  for (int i = 1; i < 8; ++i) {
    if (name == kChannels[i]) return static_cast<v1::ExpressionChannel>(i);
  }
  return v1::EXPRESSION_CHANNEL_UNSPECIFIED;
}

int Refused(const char* what, const grpc::Status& s) {
  std::fprintf(stderr, "rubictl: %s: %s (code %d)\n", what, s.error_message().c_str(),
               static_cast<int>(s.error_code()));
  return 1;
}

void Deadline(const RubiClient& c, grpc::ClientContext* ctx) {
  ctx->set_deadline(std::chrono::system_clock::now() + c.options().timeout);
}

std::string CorrText(const v1::Correlation& c) {
  return c.defined() ? absl::StrFormat("%.3f (p=%.3g)", c.r(), c.p_two_tailed()) : "undefined";
}

}  // namespace

CLI::App* AddAnalyticsCommand(CLI::App& app, AnalyticsArgs* a) {
  CLI::App* cmd = app.add_subcommand("analytics", "Classroom analytics (rubi.v1.Analytics)");
  cmd->require_subcommand(1);
  auto common = [&](CLI::App* sub) {
    sub->add_option("--classroom", a->classroom, "Classroom id")->required();
    sub->add_option("--from", a->from, "Range start (RFC 3339)");
    sub->add_option("--to", a->to, "Range end (RFC 3339)");
    sub->add_option("--csv", a->csv, "Also write the table as CSV");
  };
  const std::vector<std::string> channels = {"anger",   "disgust",  "fear",   "joy",
                                             "sadness", "surprise", "neutral"};
  a->rubigram = cmd->add_subcommand("rubigram", "Who plays with whom: nodes and edges");
  common(a->rubigram);
  a->rubigram->add_option("--weighting", a->weighting, "intervals|seconds")
      ->check(CLI::IsMember({"intervals", "seconds"}))
      ->capture_default_str();
  a->rubigram->add_option("--min-support", a->min_support, "Minimum intervals per person");
  a->preferences = cmd->add_subcommand("preferences", "Expression counts per activity");
  common(a->preferences);
  a->preferences->add_option("--channel", a->channel)->check(CLI::IsMember(channels));
  a->preferences->add_option("--threshold", a->threshold, "Count faces above this (0.95)");
  a->compare = cmd->add_subcommand("compare", "Correlate expression counts with judges' ranks");
  common(a->compare);
  a->compare->add_option("--ratings", a->ratings_file, "Judges' rankings (JSON)")->required();
  a->compare->add_option("--score", a->score, "raw|normalized|per_minute")
      ->check(CLI::IsMember({"raw", "normalized", "per_minute"}))
      ->capture_default_str();
  a->compare->add_option("--threshold", a->threshold, "Count faces above this (0.95)");
  a->timeline = cmd->add_subcommand("timeline", "Mean expression over an activity's trials");
  common(a->timeline);
  a->timeline->add_option("--activity", a->activity, "Activity name")->required();
  a->timeline->add_option("--channel", a->channel)->check(CLI::IsMember(channels));
  a->timeline->add_option("--bin", a->bin_seconds, "Bin width, seconds")->capture_default_str();
  return cmd;
}

int CmdAnalytics(RubiClient& client, const AnalyticsArgs& a) {
  auto stub = v1::Analytics::NewStub(client.channel());
  v1::TimeRange range;
  if (!Range(a, &range)) return 2;
  grpc::ClientContext ctx;
  Deadline(client, &ctx);
  Table t;
  if (a.rubigram->parsed()) {
    v1::GetRubiGramRequest req;
    req.set_classroom_id(a.classroom);
    *req.mutable_range() = range;
    req.set_weighting(a.weighting == "seconds" ? v1::RUBIGRAM_WEIGHTING_SECONDS
                                               : v1::RUBIGRAM_WEIGHTING_INTERVALS);
    req.set_min_support(a.min_support);
    v1::RubiGram g;
    grpc::Status s = stub->GetRubiGram(&ctx, req, &g);
    if (!s.ok()) return Refused("GetRubiGram", s);
    std::printf("%u intervals, %.1f s\n", g.total_intervals(), g.total_seconds());
    std::map<std::string, std::string> names;
    for (const auto& n : g.nodes()) names[n.person_id()] = n.name();
    t.header = {"kind", "a", "b", "p", "chance_corrected", "intervals", "seconds"};
    for (const auto& n : g.nodes()) {
      t.rows.push_back({"node", n.name(), "", F(n.p()), "", std::to_string(n.intervals()),
                        F(n.seconds_with_rubi(), 1)});
    }
    for (const auto& e : g.edges()) {
      t.rows.push_back({"edge", names[e.person_id_a()], names[e.person_id_b()], F(e.p_joint()),
                        F(e.chance_corrected()), std::to_string(e.intervals_together()),
                        F(e.seconds_together(), 1)});
    }
    return Emit(t, a.csv);
  }
  if (a.preferences->parsed()) {
    v1::GetActivityPreferencesRequest req;
    req.set_classroom_id(a.classroom);
    *req.mutable_range() = range;
    req.set_channel(Channel(a.channel));
    req.set_threshold(a.threshold);
    v1::ActivityPreferences p;
    grpc::Status s = stub->GetActivityPreferences(&ctx, req, &p);
    if (!s.ok()) return Refused("GetActivityPreferences", s);
    t.header = {"activity",   "trials",     "seconds",         "faces",   "raw_count",
                "normalized", "per_minute", "rank_normalized", "rank_raw"};
    for (const auto& x : p.activities()) {
      t.rows.push_back({x.name(), std::to_string(x.trials()), F(x.activity_seconds(), 1),
                        std::to_string(x.faces_seen()), std::to_string(x.raw_count()),
                        F(x.normalized_count()), F(x.per_minute()), F(x.rank_normalized(), 1),
                        F(x.rank_raw(), 1)});
    }
    return Emit(t, a.csv);
  }
  if (a.compare->parsed()) {
    v1::CompareWithRatingsRequest req;
    req.set_classroom_id(a.classroom);
    *req.mutable_range() = range;
    req.set_threshold(a.threshold);
    req.set_score(a.score == "normalized"   ? v1::PREFERENCE_SCORE_NORMALIZED
                  : a.score == "per_minute" ? v1::PREFERENCE_SCORE_PER_MINUTE
                                            : v1::PREFERENCE_SCORE_RAW_COUNT);
    try {
      std::ifstream in(a.ratings_file);
      if (!in) {
        std::fprintf(stderr, "rubictl: cannot read --ratings %s\n", a.ratings_file.c_str());
        return 2;
      }
      const nlohmann::json j = nlohmann::json::parse(in);
      for (const auto& judge : j.at("judges")) {
        auto* out = req.add_judges();
        out->set_judge(judge.value("judge", ""));
        for (const auto& [name, rank] : judge.at("ranks").items()) {
          (*out->mutable_ranks())[name] = rank.get<double>();
        }
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr,
                   "rubictl: --ratings %s: %s (expected {\"judges\": [{\"judge\": ..., "
                   "\"ranks\": {activity: rank}}]})\n",
                   a.ratings_file.c_str(), e.what());
      return 2;
    }
    v1::RatingsComparison c;
    grpc::Status s = stub->CompareWithRatings(&ctx, req, &c);
    if (!s.ok()) return Refused("CompareWithRatings", s);
    t.header = {"channel", "vs_mean_r", "vs_mean_p", "mean_r_over_judges"};
    for (const auto& j : req.judges()) t.header.push_back(j.judge());
    for (const auto& ch : c.channels()) {
      const int idx = static_cast<int>(ch.channel());
      Row r = {idx >= 1 && idx <= 7 ? kChannels[idx] : "?",
               ch.vs_mean().defined() ? F(ch.vs_mean().r(), 3) : "undefined",
               F(ch.vs_mean().p_two_tailed(), 4), F(ch.mean_r_over_judges(), 3)};
      for (const auto& pj : ch.per_judge()) r.push_back(CorrText(pj.correlation()));
      t.rows.push_back(r);
    }
    int rc = Emit(t, a.csv);
    std::printf("judges' mean pairwise r: %.3f\n", c.mean_pairwise_judge_r());
    if (c.unrated_activities_size() > 0) {
      std::printf("unrated activities: %s\n", absl::StrJoin(c.unrated_activities(), ", ").c_str());
    }
    return rc;
  }
  if (a.timeline->parsed()) {
    v1::GetExpressionTimelineRequest req;
    req.set_classroom_id(a.classroom);
    *req.mutable_range() = range;
    req.set_activity_name(a.activity);
    req.set_channel(Channel(a.channel));
    req.set_bin_width_seconds(a.bin_seconds);
    v1::ExpressionTimeline tl;
    grpc::Status s = stub->GetExpressionTimeline(&ctx, req, &tl);
    if (!s.ok()) return Refused("GetExpressionTimeline", s);
    std::printf("%s: %u trials\n", tl.activity_name().c_str(), tl.trials());
    t.header = {"start_s", "mean", "std", "trials", "trials_running", "sightings"};
    for (const auto& b : tl.bins()) {
      t.rows.push_back({F(b.start_offset_seconds(), 1), F(b.mean()), F(b.std()),
                        std::to_string(b.trials()), std::to_string(b.trials_running()),
                        std::to_string(b.sightings())});
    }
    return Emit(t, a.csv);
  }
  return 2;
}

}  // namespace rubi::client
