// rubictl's unknown-face subcommands (rubi.v1.People, teacher data;
// docs/faces.md "Naming unknown faces"):
//
//   rubictl unknown list  --classroom C [--min-size N] [--max-faces N] [--threshold D]
//     One line per cluster, largest first: cluster id, size, first/last seen
//     (RFC 3339), activities, then the member sighting ids.
//   rubictl unknown label --classroom C --sightings s_1,s_2,...
//                         (--person p_3 | --new-name NAME --role toddler|adult|teacher)
//     Names those sightings (the members the teacher checked) and prints the
//     person and the counts.
// Exit codes: 0 ok, 1 the daemon refused (its message is printed), 2 bad
// local input.
#ifndef RUBI_CLIENT_RUBICTL_UNKNOWN_H_
#define RUBI_CLIENT_RUBICTL_UNKNOWN_H_

#include <cstdint>
#include <string>
#include <vector>

#include "CLI/CLI.hpp"
#include "client/rubi_client.h"

namespace rubi::client {

struct UnknownArgs {
  std::string classroom;
  uint32_t min_size = 0, max_faces = 0;
  float threshold = 0.0f;
  std::vector<std::string> sightings;
  std::string person, new_name, role = "toddler";
  CLI::App* list = nullptr;
  CLI::App* label = nullptr;
};

// Adds `unknown` with `list` and `label` to `app`.
CLI::App* AddUnknownCommand(CLI::App& app, UnknownArgs* args);
int CmdUnknown(RubiClient& client, const UnknownArgs& args);

}  // namespace rubi::client

#endif  // RUBI_CLIENT_RUBICTL_UNKNOWN_H_
