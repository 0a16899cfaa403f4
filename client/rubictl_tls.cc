#include "client/rubictl_tls.h"

#include <cstdio>
#include <fstream>
#include <sstream>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "server/tls_certs.h"

namespace rubi::client {
namespace {

using server::PemPair;

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "rubictl: %s\n", s.ToString().c_str());
  return 1;
}

absl::StatusOr<std::string> ReadText(const std::string& path, const char* flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrFormat("cannot read %s %s", flag, path));
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

absl::StatusOr<PemPair> ReadCa(const TlsCommandArgs& a) {
  auto cert = ReadText(a.ca_cert, "--ca-cert");
  if (!cert.ok()) return cert.status();
  auto key = ReadText(a.ca_key, "--ca-key");
  if (!key.ok()) return key.status();
  return PemPair{*std::move(cert), *std::move(key)};
}

// "valid until ..., names [...]" of the certificate just made.
std::string Describe(const PemPair& pair) {
  auto certs = server::ParseCertificates(pair.cert_pem, "the new certificate");
  if (!certs.ok() || certs->empty()) return "";
  X509* c = (*certs)[0].get();
  std::string out = absl::StrCat("valid until ", server::FormatAsn1Time(X509_get0_notAfter(c)));
  const std::vector<std::string> sans = server::SubjectAltNames(c);
  if (!sans.empty()) absl::StrAppend(&out, ", names ", absl::StrJoin(sans, " "));
  return out;
}

int Write(const PemPair& pair, const std::string& cert_path, const std::string& key_path) {
  if (absl::Status s = server::WritePemFiles(pair, cert_path, key_path); !s.ok()) return Fail(s);
  std::printf("wrote %s (%s)\nwrote %s (private key, mode 0600: keep it secret)\n",
              cert_path.c_str(), Describe(pair).c_str(), key_path.c_str());
  return 0;
}

}  // namespace

CLI::App* AddTlsCommand(CLI::App& app, TlsCommandArgs* args) {
  CLI::App* tls = app.add_subcommand("tls", "Make TLS certificates for rubid and its clients");
  tls->require_subcommand(1);
  args->new_ca = tls->add_subcommand("new-ca", "Make a private CA (once per classroom or school)");
  args->new_ca->add_option("--name", args->name, "CA name (default \"rubi classroom CA\")");
  args->new_ca->add_option("--out-cert", args->out_cert, "CA certificate file (default ca.crt)");
  args->new_ca->add_option("--out-key", args->out_key,
                           "CA private key file (mode 0600, default ca.key)");

  args->new_server =
      tls->add_subcommand("new-server", "Make rubid's certificate, signed by the CA");
  args->new_server
      ->add_option("--host", args->hosts, "DNS name or IP address clients dial (repeatable)")
      ->required();
  args->new_server->add_option("--name", args->name, "Certificate name (default: first --host)");
  args->new_server->add_option("--out-cert", args->out_cert,
                               "Certificate file (default server.crt)");
  args->new_server->add_option("--out-key", args->out_key,
                               "Private key file (mode 0600, default server.key)");

  args->new_client = tls->add_subcommand(
      "new-client", "Make a client certificate for mutual TLS, signed by the CA");
  args->new_client->add_option("--name", args->name, "Client name, e.g. robot-1")->required();
  args->new_client->add_option("--out-cert", args->out_cert, "Certificate file (default N.crt)");
  args->new_client->add_option("--out-key", args->out_key,
                               "Private key file (mode 0600, default N.key)");
  for (CLI::App* signed_cmd : {args->new_server, args->new_client}) {
    signed_cmd->add_option("--ca-cert", args->ca_cert, "CA certificate (rubictl tls new-ca)")
        ->required();
    signed_cmd->add_option("--ca-key", args->ca_key, "CA private key")->required();
  }
  for (CLI::App* cmd : {args->new_ca, args->new_server, args->new_client}) {
    cmd->add_option("--days", args->days, "Validity in days (CA 3650, others 825)")
        ->check(CLI::Range(1, server::kMaxValidDays));
  }
  return tls;
}

int CmdTls(const TlsCommandArgs& a) {
  // Defaults are applied here rather than with CLI11's default_val, because
  // the three subcommands bind the same variables.
  auto or_default = [](const std::string& v, const std::string& d) { return v.empty() ? d : v; };
  server::CertSpec spec;
  spec.common_name = a.name;
  if (a.new_ca->parsed()) {
    spec.common_name = or_default(a.name, "rubi classroom CA");
    spec.valid_days = a.days > 0 ? a.days : server::kDefaultCaDays;
    auto ca = server::MakeCa(spec);
    if (!ca.ok()) return Fail(ca.status());
    const std::string out_cert = or_default(a.out_cert, "ca.crt");
    const std::string out_key = or_default(a.out_key, "ca.key");
    if (int rc = Write(*ca, out_cert, out_key)) return rc;
    std::printf(
        "give %s to every client (--tls-ca) and, for mutual TLS, to rubid "
        "(tls.client_ca_file); keep %s offline: it signs certificates\n",
        out_cert.c_str(), out_key.c_str());
    return 0;
  }
  auto ca = ReadCa(a);
  if (!ca.ok()) return Fail(ca.status());
  spec.valid_days = a.days > 0 ? a.days : server::kDefaultLeafDays;
  if (a.new_server->parsed()) {
    spec.hosts = a.hosts;
    spec.common_name = or_default(a.name, a.hosts.front());
    auto cert = server::MakeLeaf(server::LeafKind::kServer, spec, *ca);
    if (!cert.ok()) return Fail(cert.status());
    const std::string out_cert = or_default(a.out_cert, "server.crt");
    const std::string out_key = or_default(a.out_key, "server.key");
    if (int rc = Write(*cert, out_cert, out_key)) return rc;
    std::printf(
        "rubid: tls.cert_file: %s and tls.key_file: %s (or --tls-cert-file, "
        "--tls-key-file)\n",
        out_cert.c_str(), out_key.c_str());
    return 0;
  }
  auto cert = server::MakeLeaf(server::LeafKind::kClient, spec, *ca);
  if (!cert.ok()) return Fail(cert.status());
  const std::string out_cert = or_default(a.out_cert, a.name + ".crt");
  const std::string out_key = or_default(a.out_key, a.name + ".key");
  if (int rc = Write(*cert, out_cert, out_key)) return rc;
  std::printf("client: --tls-cert %s --tls-key %s\n", out_cert.c_str(), out_key.c_str());
  return 0;
}

}  // namespace rubi::client
