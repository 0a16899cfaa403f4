// rubid's TLS files, read and checked once at startup (docs/configuration.md,
// "TLS"), so a wrong file is a startup error naming the file and the problem
// rather than a daemon whose every handshake fails.
//
// Contract of LoadServerTls:
// - cert_file: PEM chain, leaf first; key_file: its unencrypted PEM private
//   key; client_ca_file (optional): PEM certificates that client certificates
//   must chain to (mutual TLS).
// - NOT_FOUND: a file is missing or unreadable. INVALID_ARGUMENT: not PEM
//   (or a block does not parse), or the key does not belong to the leaf
//   certificate (X509_check_private_key). FAILED_PRECONDITION: the leaf
//   certificate has expired or is not valid yet at `now` (the message says
//   when). Every message names the YAML key, the flag and the path.
// - Warnings (returned, not logged, so rubid logs them and tests read them):
//   a key file readable by group or others, a leaf certificate that expires
//   within 30 days, a client CA that has expired.
// No gRPC; thread-safe.
#ifndef RUBI_SERVER_TLS_FILES_H_
#define RUBI_SERVER_TLS_FILES_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace rubi::server {

struct ServerTlsFiles {
  std::string cert_chain_pem;
  std::string private_key_pem;
  std::string client_ca_pem;  // empty: clients are not asked for a certificate
  std::string summary;        // subject, SANs and expiry of the leaf, for the startup log
  std::vector<std::string> warnings;
};

absl::StatusOr<ServerTlsFiles> LoadServerTls(const std::string& cert_file,
                                             const std::string& key_file,
                                             const std::string& client_ca_file,
                                             absl::Time now = absl::Now());

}  // namespace rubi::server

#endif  // RUBI_SERVER_TLS_FILES_H_
