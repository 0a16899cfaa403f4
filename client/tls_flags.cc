#include "client/tls_flags.h"

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"

namespace rubi::client {
namespace {

// The file's text, which must contain a PEM block whose label ends in
// `label_suffix` ("CERTIFICATE", "PRIVATE KEY").
absl::StatusOr<std::string> ReadPem(const std::string& path, const std::string& flag,
                                    const std::string& label_suffix) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", flag, " ", path));
  std::stringstream text;
  text << in.rdbuf();
  std::string pem = text.str();
  if (pem.find(absl::StrCat(label_suffix, "-----")) == std::string::npos ||
      pem.find("-----BEGIN ") == std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat(
        flag, " ", path, " is not PEM: it has no '-----BEGIN ... ", label_suffix, "-----' block"));
  }
  return pem;
}

}  // namespace

void AddTlsFlags(CLI::App* app, TlsFlags* flags) {
  app->add_option("--tls-ca", flags->ca_file,
                  "TLS: PEM CA certificate(s) to trust for rubid's certificate (rubictl tls "
                  "new-ca); any --tls-* flag turns TLS on");
  app->add_option("--tls-cert", flags->cert_file,
                  "TLS: PEM client certificate for mutual TLS (rubictl tls new-client)");
  app->add_option("--tls-key", flags->key_file, "TLS: PEM private key of --tls-cert");
  app->add_option("--tls-server-name", flags->server_name,
                  "TLS: name to check rubid's certificate against instead of the --target host");
}

absl::StatusOr<TlsOptions> LoadTlsOptions(const TlsFlags& flags) {
  TlsOptions tls;
  tls.enabled = !flags.ca_file.empty() || !flags.cert_file.empty() || !flags.key_file.empty() ||
                !flags.server_name.empty();
  if (!tls.enabled) return tls;
  if (flags.cert_file.empty() != flags.key_file.empty()) {
    return absl::InvalidArgumentError(flags.cert_file.empty()
                                          ? "--tls-key needs --tls-cert (the client certificate)"
                                          : "--tls-cert needs --tls-key (its private key)");
  }
  if (!flags.ca_file.empty()) {
    auto ca = ReadPem(flags.ca_file, "--tls-ca", "CERTIFICATE");
    if (!ca.ok()) return ca.status();
    tls.root_certs_pem = *std::move(ca);
  }
  if (!flags.cert_file.empty()) {
    auto cert = ReadPem(flags.cert_file, "--tls-cert", "CERTIFICATE");
    if (!cert.ok()) return cert.status();
    auto key = ReadPem(flags.key_file, "--tls-key", "PRIVATE KEY");
    if (!key.ok()) return key.status();
    tls.cert_chain_pem = *std::move(cert);
    tls.private_key_pem = *std::move(key);
  }
  tls.server_name = flags.server_name;
  return tls;
}

}  // namespace rubi::client
