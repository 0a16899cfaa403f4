// rubictl's data-lifecycle subcommands (rubi.v1.Admin, admin credentials;
// docs/data-lifecycle.md):
//
//   rubictl admin purge-expired
//     Runs the retention policy now; prints what was removed and the
//     cut-offs.
//   rubictl admin purge-classroom ID --yes
//     Deletes everything stored about classroom ID (refused without --yes).
//   rubictl admin export-person p_N -o FILE.json
//     Everything stored about one person as one JSON document (the parts
//     rubid sends are joined), written to a new file of mode 0600.
//   rubictl admin audit [--since RFC3339] [--after-id N] [--limit N]
//     The audit log, oldest first: id, time, credential, action, target,
//     details.
// Exit codes: 0 ok, 1 the daemon refused (its message is printed), 2 bad
// local input (no --yes, an existing output file, a bad --since).
#ifndef RUBI_CLIENT_RUBICTL_ADMIN_H_
#define RUBI_CLIENT_RUBICTL_ADMIN_H_

#include <cstdint>
#include <string>

#include "CLI/CLI.hpp"
#include "client/rubi_client.h"

namespace rubi::client {

struct AdminArgs {
  std::string classroom, person, out, since;
  bool yes = false;
  uint64_t after_id = 0;
  uint32_t limit = 0;
  CLI::App* purge_expired = nullptr;
  CLI::App* purge_classroom = nullptr;
  CLI::App* export_person = nullptr;
  CLI::App* audit = nullptr;
};

// Adds `admin` with its four subcommands to `app`.
CLI::App* AddAdminCommand(CLI::App& app, AdminArgs* args);
int CmdAdmin(RubiClient& client, const AdminArgs& args);

}  // namespace rubi::client

#endif  // RUBI_CLIENT_RUBICTL_ADMIN_H_
