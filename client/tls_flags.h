// The --tls-* flags of every rubid client (rubictl, rubi-robot-sim,
// rubi-dashboard) and their translation into TlsOptions
// (client/rubi_client.h), kept here so the three tools cannot drift apart.
//
//   --tls-ca FILE           PEM CA certificate(s) trusted for rubid's certificate
//   --tls-cert FILE         PEM client certificate (mutual TLS; with --tls-key)
//   --tls-key FILE          its PEM private key
//   --tls-server-name NAME  name to check rubid's certificate against instead
//                           of the --target host (certificate for a DNS name,
//                           dialled by IP address)
//
// TLS is on when any of them is given (without --tls-ca gRPC's default roots
// are trusted); with none the channel is plaintext, as before. LoadTlsOptions
// reads the files: NOT_FOUND names the flag and path of an unreadable one,
// INVALID_ARGUMENT a file without the expected PEM block or --tls-cert
// without --tls-key (or the reverse). The files are not parsed further here;
// rubid's handshake judges them.
#ifndef RUBI_CLIENT_TLS_FLAGS_H_
#define RUBI_CLIENT_TLS_FLAGS_H_

#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "client/rubi_client.h"

namespace rubi::client {

struct TlsFlags {
  std::string ca_file, cert_file, key_file, server_name;
};

void AddTlsFlags(CLI::App* app, TlsFlags* flags);
absl::StatusOr<TlsOptions> LoadTlsOptions(const TlsFlags& flags);

}  // namespace rubi::client

#endif  // RUBI_CLIENT_TLS_FLAGS_H_
