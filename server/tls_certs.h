// Certificates for rubid's TLS (docs/configuration.md, "TLS"), made and read
// with the OpenSSL C API and no gRPC, shared by rubid (startup checks,
// server/tls_files.h), `rubictl tls ...` and the tests.
//
// Contract:
// - Every key is a fresh EC P-256 key, written as unencrypted PKCS#8 PEM
//   ("BEGIN PRIVATE KEY"); certificates are X.509 v3, SHA-256 signed, with a
//   random 127-bit serial, valid from 5 minutes before `now` (robot and server
//   clocks drift) for `valid_days`.
// - MakeCa: self-signed, CA:TRUE pathlen 0 (critical), keyCertSign + cRLSign.
// - MakeLeaf: signed by the CA, CA:FALSE, digitalSignature, extended key usage
//   serverAuth (kServer) or clientAuth (kClient), subjectAltName with one
//   IP entry per IPv4/IPv6 literal in `hosts` and one DNS entry per other name
//   (a server needs at least one host; a client's hosts may be empty).
//   Host names are checked (letters, digits, '-', '.', an optional leading
//   "*."), so nothing a user types can reach OpenSSL's extension parser.
// - WritePemFiles never overwrites: both paths must be new (O_EXCL, so no
//   symlink is followed); the key is created mode 0600, the certificate 0644.
// - Errors: INVALID_ARGUMENT for bad input (name, host, days, a CA that is
//   not a CA or whose key does not match), FAILED_PRECONDITION for an existing
//   output file, INTERNAL with OpenSSL's error text when OpenSSL fails.
// Thread-safe (no shared state).
#ifndef RUBI_SERVER_TLS_CERTS_H_
#define RUBI_SERVER_TLS_CERTS_H_

#include <openssl/evp.h>
#include <openssl/x509.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace rubi::server {

struct X509Deleter {
  void operator()(X509* x) const { X509_free(x); }
};
struct EvpPkeyDeleter {
  void operator()(EVP_PKEY* k) const { EVP_PKEY_free(k); }
};
using X509Ptr = std::unique_ptr<X509, X509Deleter>;
using EvpPkeyPtr = std::unique_ptr<EVP_PKEY, EvpPkeyDeleter>;

// A certificate and its private key, both PEM.
struct PemPair {
  std::string cert_pem;
  std::string key_pem;
};

enum class LeafKind { kServer, kClient };

constexpr int kDefaultCaDays = 3650;   // ten years: the CA is made once per classroom
constexpr int kDefaultLeafDays = 825;  // about two years, the longest most TLS clients accept
constexpr int kMaxValidDays = 36500;

struct CertSpec {
  std::string common_name;
  std::vector<std::string> hosts;  // subjectAltName entries (leaf certificates only)
  int valid_days = kDefaultLeafDays;
  absl::Time now = absl::Now();
};

absl::StatusOr<PemPair> MakeCa(const CertSpec& spec);
absl::StatusOr<PemPair> MakeLeaf(LeafKind kind, const CertSpec& spec, const PemPair& ca);

// True for an IPv4 or IPv6 literal (what goes into an IP subjectAltName).
bool IsIpLiteral(const std::string& host);

absl::Status WritePemFiles(const PemPair& pair, const std::string& cert_path,
                           const std::string& key_path);

// Every certificate in `pem`, in order; INVALID_ARGUMENT naming `origin` when
// there is none or one does not parse.
absl::StatusOr<std::vector<X509Ptr>> ParseCertificates(const std::string& pem,
                                                       const std::string& origin);
absl::StatusOr<EvpPkeyPtr> ParsePrivateKey(const std::string& pem, const std::string& origin);

// "2027-03-01 12:00:00 UTC" for a certificate time.
std::string FormatAsn1Time(const ASN1_TIME* t);
// The certificate's subjectAltName entries as "DNS:name" / "IP:addr".
std::vector<std::string> SubjectAltNames(X509* cert);

// The last OpenSSL error queue entries as text (and clears the queue).
std::string OpenSslErrors();

}  // namespace rubi::server

#endif  // RUBI_SERVER_TLS_CERTS_H_
