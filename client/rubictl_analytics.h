// rubictl's analytics subcommands (rubi.v1.Analytics, teacher data):
//
//   rubictl analytics rubigram    --classroom C [--from T] [--to T]
//                                 [--weighting intervals|seconds] [--min-support N]
//   rubictl analytics preferences --classroom C [--from T] [--to T] [--channel joy]
//                                 [--threshold 0.95]
//   rubictl analytics compare     --classroom C --ratings FILE.json [--score raw|normalized|
//                                 per_minute] [--threshold X]
//   rubictl analytics timeline    --classroom C --activity NAME [--channel joy] [--bin S]
//
// Every subcommand prints a table and, with --csv FILE, also writes it as CSV
// (one header row, then one row per table row). Times are RFC 3339. The
// ratings file is {"judges": [{"judge": "T1", "ranks": {"Bus Song": 1, ...}}]}
// with 1 = liked least; ties are allowed (average ranks, as the daemon does).
// Exit codes: 0 ok, 1 the daemon refused (its message is printed), 2 bad
// local input (unreadable ratings file, bad time).
#ifndef RUBI_CLIENT_RUBICTL_ANALYTICS_H_
#define RUBI_CLIENT_RUBICTL_ANALYTICS_H_

#include <cstdint>
#include <string>

#include "CLI/CLI.hpp"
#include "client/rubi_client.h"

namespace rubi::client {

struct AnalyticsArgs {
  std::string classroom, from, to, csv;
  std::string weighting = "intervals";
  uint32_t min_support = 0;
  std::string channel = "joy";
  double threshold = 0.0;  // 0: the daemon's default (0.95)
  std::string ratings_file, score = "raw";
  std::string activity;
  double bin_seconds = 5.0;
  CLI::App* rubigram = nullptr;
  CLI::App* preferences = nullptr;
  CLI::App* compare = nullptr;
  CLI::App* timeline = nullptr;
};

// Adds `analytics` and its four subcommands to `app`.
CLI::App* AddAnalyticsCommand(CLI::App& app, AnalyticsArgs* args);
int CmdAnalytics(RubiClient& client, const AnalyticsArgs& args);

}  // namespace rubi::client

#endif  // RUBI_CLIENT_RUBICTL_ANALYTICS_H_
