// rubictl's certificate subcommands: a private CA for one classroom or
// school, and certificates it signs for rubid and for clients, so nobody has
// to learn openssl (docs/configuration.md, "TLS"). They talk to no daemon.
//
//   rubictl tls new-ca     [--name N] [--days 3650] [--out-cert ca.crt] [--out-key ca.key]
//   rubictl tls new-server --ca-cert ca.crt --ca-key ca.key --host NAME_OR_IP [--host ...]
//                          [--name N] [--days 825] [--out-cert server.crt] [--out-key server.key]
//   rubictl tls new-client --ca-cert ca.crt --ca-key ca.key --name N [--days 825]
//                          [--out-cert N.crt] [--out-key N.key]
//
// Keys are EC P-256, written mode 0600; no existing file is ever overwritten
// (server/tls_certs.h has the certificates' exact contents). On success one
// line per written file goes to stdout, then how to use them.
// Exit codes: 0 written, 1 refused (bad input, unreadable CA, existing file).
#ifndef RUBI_CLIENT_RUBICTL_TLS_H_
#define RUBI_CLIENT_RUBICTL_TLS_H_

#include <string>
#include <vector>

#include "CLI/CLI.hpp"

namespace rubi::client {

struct TlsCommandArgs {
  std::string name, ca_cert, ca_key, out_cert, out_key;
  std::vector<std::string> hosts;
  int days = 0;  // 0: the kind's default
  CLI::App* new_ca = nullptr;
  CLI::App* new_server = nullptr;
  CLI::App* new_client = nullptr;
};

// Adds `tls` and its three subcommands to `app`.
CLI::App* AddTlsCommand(CLI::App& app, TlsCommandArgs* args);
int CmdTls(const TlsCommandArgs& args);

}  // namespace rubi::client

#endif  // RUBI_CLIENT_RUBICTL_TLS_H_
