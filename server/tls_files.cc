#include "server/tls_files.h"

#include <openssl/err.h>
#include <openssl/x509.h>
#include <sys/stat.h>

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "server/tls_certs.h"

namespace rubi::server {
namespace {

constexpr char kCertKey[] = "tls.cert_file (--tls-cert-file)";
constexpr char kKeyKey[] = "tls.key_file (--tls-key-file)";
constexpr char kClientCaKey[] = "tls.client_ca_file (--tls-client-ca-file)";
constexpr int kExpiryWarningDays = 30;

absl::StatusOr<std::string> ReadFile(const std::string& path, const char* key) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrFormat("cannot read %s %s", key, path));
  }
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

std::string Subject(X509* cert) {
  char buf[256];
  X509_NAME_oneline(X509_get_subject_name(cert), buf, sizeof(buf));
  return buf;
}

}  // namespace

absl::StatusOr<ServerTlsFiles> LoadServerTls(const std::string& cert_file,
                                             const std::string& key_file,
                                             const std::string& client_ca_file, absl::Time now) {
  ServerTlsFiles out;
  auto cert_pem = ReadFile(cert_file, kCertKey);
  if (!cert_pem.ok()) return cert_pem.status();
  auto key_pem = ReadFile(key_file, kKeyKey);
  if (!key_pem.ok()) return key_pem.status();
  auto chain = ParseCertificates(*cert_pem, absl::StrCat(kCertKey, " ", cert_file));
  if (!chain.ok()) return chain.status();
  auto key = ParsePrivateKey(*key_pem, absl::StrCat(kKeyKey, " ", key_file));
  if (!key.ok()) return key.status();
  X509* leaf = (*chain)[0].get();
  if (X509_check_private_key(leaf, key->get()) != 1) {
    ERR_clear_error();
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s %s does not belong to the certificate in %s %s (%s): the key and the first "
        "certificate of the chain must be made together (rubictl tls new-server writes both)",
        kKeyKey, key_file, kCertKey, cert_file, Subject(leaf)));
  }
  time_t now_t = absl::ToTimeT(now);
  const ASN1_TIME* not_after = X509_get0_notAfter(leaf);
  const ASN1_TIME* not_before = X509_get0_notBefore(leaf);
  if (X509_cmp_time(not_after, &now_t) < 0) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the certificate in %s %s (%s) expired on %s; make a new one (rubictl tls new-server)",
        kCertKey, cert_file, Subject(leaf), FormatAsn1Time(not_after)));
  }
  if (X509_cmp_time(not_before, &now_t) > 0) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the certificate in %s %s (%s) is not valid before %s; check this machine's clock",
        kCertKey, cert_file, Subject(leaf), FormatAsn1Time(not_before)));
  }
  time_t soon = now_t + kExpiryWarningDays * 86400;
  if (X509_cmp_time(not_after, &soon) < 0) {
    out.warnings.push_back(absl::StrFormat(
        "the certificate in %s %s expires on %s (within %d days); make a new one soon", kCertKey,
        cert_file, FormatAsn1Time(not_after), kExpiryWarningDays));
  }
  struct stat st;
  if (stat(key_file.c_str(), &st) == 0 && (st.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    out.warnings.push_back(absl::StrFormat(
        "%s %s is readable by group or others (mode %04o): anyone who reads it can impersonate "
        "rubid; run chmod 600 %s",
        kKeyKey, key_file, st.st_mode & 07777, key_file));
  }
  if (!client_ca_file.empty()) {
    auto ca_pem = ReadFile(client_ca_file, kClientCaKey);
    if (!ca_pem.ok()) return ca_pem.status();
    auto cas = ParseCertificates(*ca_pem, absl::StrCat(kClientCaKey, " ", client_ca_file));
    if (!cas.ok()) return cas.status();
    for (const X509Ptr& ca : *cas) {
      if (X509_cmp_time(X509_get0_notAfter(ca.get()), &now_t) < 0) {
        out.warnings.push_back(absl::StrFormat(
            "%s %s: CA %s expired on %s; no client certificate will verify against it",
            kClientCaKey, client_ca_file, Subject(ca.get()),
            FormatAsn1Time(X509_get0_notAfter(ca.get()))));
      }
    }
    out.client_ca_pem = *std::move(ca_pem);
  }
  const std::vector<std::string> sans = SubjectAltNames(leaf);
  out.summary = absl::StrFormat("%s, names [%s], valid until %s%s", Subject(leaf),
                                absl::StrJoin(sans, ", "), FormatAsn1Time(not_after),
                                client_ca_file.empty() ? "" : "; client certificates required");
  out.cert_chain_pem = *std::move(cert_pem);
  out.private_key_pem = *std::move(key_pem);
  return out;
}

}  // namespace rubi::server
