#include "server/tls_certs.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <openssl/bio.h>
#include <openssl/bn.h>
#include <openssl/ec.h>
#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/x509v3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cstring>
#include <ctime>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace rubi::server {
namespace {

struct BioDeleter {
  void operator()(BIO* b) const { BIO_free(b); }
};
using BioPtr = std::unique_ptr<BIO, BioDeleter>;

absl::Status OpenSslError(const std::string& what) {
  return absl::InternalError(absl::StrCat(what, ": ", OpenSslErrors()));
}

BioPtr ReadBio(const std::string& text) {
  return BioPtr(BIO_new_mem_buf(text.data(), static_cast<int>(text.size())));
}

std::string BioText(BIO* bio) {
  char* data = nullptr;
  const long n = BIO_get_mem_data(bio, &data);
  return n > 0 ? std::string(data, static_cast<size_t>(n)) : std::string();
}

// A DNS name as it may appear in a certificate: labels of letters, digits
// and '-', optionally starting with one "*." wildcard label.
bool IsDnsName(const std::string& host) {
  std::string rest = host;
  if (rest.rfind("*.", 0) == 0) rest = rest.substr(2);
  if (rest.empty() || rest.size() > 253) return false;
  size_t label = 0;
  for (size_t i = 0; i <= rest.size(); ++i) {
    if (i == rest.size() || rest[i] == '.') {
      if (label == 0 || label > 63 || rest[i - 1] == '-' || rest[i - label] == '-') return false;
      label = 0;
      continue;
    }
    const unsigned char c = static_cast<unsigned char>(rest[i]);
    if (!(std::isalnum(c) || c == '-')) return false;
    ++label;
  }
  return true;
}

absl::Status CheckSpec(const CertSpec& spec) {
  if (spec.common_name.empty() || spec.common_name.size() > 64) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "certificate name '%s' must be 1-64 characters (X.509 limit)", spec.common_name));
  }
  for (char c : spec.common_name) {
    if (std::iscntrl(static_cast<unsigned char>(c))) {
      return absl::InvalidArgumentError("certificate name contains a control character");
    }
  }
  if (spec.valid_days < 1 || spec.valid_days > kMaxValidDays) {
    return absl::InvalidArgumentError(
        absl::StrFormat("validity must be 1..%d days, got %d", kMaxValidDays, spec.valid_days));
  }
  for (const std::string& host : spec.hosts) {
    if (!IsIpLiteral(host) && !IsDnsName(host)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "host '%s' is neither an IP address nor a DNS name (letters, digits, '-' and '.')",
          host));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<EvpPkeyPtr> NewP256Key() {
  EvpPkeyPtr key(EVP_EC_gen("P-256"));
  if (!key) return OpenSslError("cannot generate an EC P-256 key");
  return key;
}

absl::Status AddExtension(X509* cert, X509* issuer, int nid, const std::string& value) {
  X509V3_CTX ctx;
  X509V3_set_ctx_nodb(&ctx);
  X509V3_set_ctx(&ctx, issuer, cert, nullptr, nullptr, 0);
  X509_EXTENSION* ext = X509V3_EXT_conf_nid(nullptr, &ctx, nid, value.c_str());
  if (ext == nullptr) return OpenSslError(absl::StrCat("cannot make extension ", OBJ_nid2sn(nid)));
  const int added = X509_add_ext(cert, ext, -1);
  X509_EXTENSION_free(ext);
  if (added != 1) return OpenSslError(absl::StrCat("cannot add extension ", OBJ_nid2sn(nid)));
  return absl::OkStatus();
}

// Subject, serial, validity and public key of a new certificate.
absl::StatusOr<X509Ptr> NewCertificate(const CertSpec& spec, EVP_PKEY* key) {
  X509Ptr cert(X509_new());
  if (!cert || X509_set_version(cert.get(), 2) != 1) return OpenSslError("X509_new failed");
  BIGNUM* serial = BN_new();
  const bool serial_ok = serial != nullptr &&
                         BN_rand(serial, 127, BN_RAND_TOP_ANY, BN_RAND_BOTTOM_ANY) == 1 &&
                         BN_to_ASN1_INTEGER(serial, X509_get_serialNumber(cert.get())) != nullptr;
  BN_free(serial);
  if (!serial_ok) return OpenSslError("cannot draw a certificate serial number");
  time_t now = absl::ToTimeT(spec.now);
  if (X509_time_adj_ex(X509_getm_notBefore(cert.get()), 0, -300, &now) == nullptr ||
      X509_time_adj_ex(X509_getm_notAfter(cert.get()), spec.valid_days, 0, &now) == nullptr) {
    return OpenSslError("cannot set the certificate's validity");
  }
  X509_NAME* name = X509_get_subject_name(cert.get());
  const auto* cn = reinterpret_cast<const unsigned char*>(spec.common_name.c_str());
  if (X509_NAME_add_entry_by_txt(name, "O", MBSTRING_ASC,
                                 reinterpret_cast<const unsigned char*>("rubi"), -1, -1, 0) != 1 ||
      X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_UTF8, cn, -1, -1, 0) != 1) {
    return OpenSslError("cannot set the certificate's subject");
  }
  if (X509_set_pubkey(cert.get(), key) != 1) return OpenSslError("X509_set_pubkey failed");
  return cert;
}

absl::StatusOr<PemPair> Finish(X509* cert, EVP_PKEY* key, EVP_PKEY* signer) {
  if (X509_sign(cert, signer, EVP_sha256()) == 0) return OpenSslError("signing failed");
  BioPtr cert_bio(BIO_new(BIO_s_mem())), key_bio(BIO_new(BIO_s_mem()));
  if (!cert_bio || !key_bio || PEM_write_bio_X509(cert_bio.get(), cert) != 1 ||
      PEM_write_bio_PrivateKey(key_bio.get(), key, nullptr, nullptr, 0, nullptr, nullptr) != 1) {
    return OpenSslError("cannot write PEM");
  }
  return PemPair{BioText(cert_bio.get()), BioText(key_bio.get())};
}

// Creates `path` (which must not exist) with `mode` and writes `text`.
absl::Status WriteNewFile(const std::string& path, const std::string& text, mode_t mode) {
  const int fd = open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL, mode);
  if (fd < 0) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "cannot create %s (%s); it must not exist yet", path, std::strerror(errno)));
  }
  const bool written = write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
  if (close(fd) != 0 || !written) {
    return absl::UnavailableError(absl::StrCat("cannot write ", path));
  }
  return absl::OkStatus();
}

int NoPassphrase(char* /*buf*/, int /*size*/, int /*rwflag*/, void* /*u*/) { return 0; }

}  // namespace

std::string OpenSslErrors() {
  std::vector<std::string> parts;
  while (unsigned long e = ERR_get_error()) {
    char buf[256];
    ERR_error_string_n(e, buf, sizeof(buf));
    parts.push_back(buf);
  }
  return parts.empty() ? "unknown OpenSSL error" : absl::StrJoin(parts, "; ");
}

bool IsIpLiteral(const std::string& host) {
  unsigned char buf[16];
  return inet_pton(AF_INET, host.c_str(), buf) == 1 || inet_pton(AF_INET6, host.c_str(), buf) == 1;
}

absl::StatusOr<PemPair> MakeCa(const CertSpec& spec) {
  if (absl::Status s = CheckSpec(spec); !s.ok()) return s;
  auto key = NewP256Key();
  if (!key.ok()) return key.status();
  auto cert = NewCertificate(spec, key->get());
  if (!cert.ok()) return cert.status();
  X509* c = cert->get();
  if (X509_set_issuer_name(c, X509_get_subject_name(c)) != 1) {
    return OpenSslError("cannot set the issuer");
  }
  for (auto [nid, value] : {std::pair{NID_basic_constraints, "critical,CA:TRUE,pathlen:0"},
                            std::pair{NID_key_usage, "critical,keyCertSign,cRLSign"},
                            std::pair{NID_subject_key_identifier, "hash"}}) {
    if (absl::Status s = AddExtension(c, c, nid, value); !s.ok()) return s;
  }
  return Finish(c, key->get(), key->get());
}

absl::StatusOr<PemPair> MakeLeaf(LeafKind kind, const CertSpec& spec, const PemPair& ca) {
  if (absl::Status s = CheckSpec(spec); !s.ok()) return s;
  if (kind == LeafKind::kServer && spec.hosts.empty()) {
    return absl::InvalidArgumentError(
        "a server certificate needs at least one host (the DNS name or IP address clients dial)");
  }
  auto ca_certs = ParseCertificates(ca.cert_pem, "the CA certificate");
  if (!ca_certs.ok()) return ca_certs.status();
  auto ca_key = ParsePrivateKey(ca.key_pem, "the CA key");
  if (!ca_key.ok()) return ca_key.status();
  X509* issuer = (*ca_certs)[0].get();
  if (X509_check_ca(issuer) < 1) {
    return absl::InvalidArgumentError(
        "the CA certificate is not a CA (no basicConstraints CA:TRUE); pass the files "
        "`rubictl tls new-ca` wrote");
  }
  if (X509_check_private_key(issuer, ca_key->get()) != 1) {
    ERR_clear_error();
    return absl::InvalidArgumentError("the CA key does not belong to the CA certificate");
  }
  auto key = NewP256Key();
  if (!key.ok()) return key.status();
  auto cert = NewCertificate(spec, key->get());
  if (!cert.ok()) return cert.status();
  X509* c = cert->get();
  if (X509_set_issuer_name(c, X509_get_subject_name(issuer)) != 1) {
    return OpenSslError("cannot set the issuer");
  }
  std::vector<std::string> sans;
  for (const std::string& host : spec.hosts) {
    sans.push_back(absl::StrCat(IsIpLiteral(host) ? "IP:" : "DNS:", host));
  }
  std::vector<std::pair<int, std::string>> exts = {
      {NID_basic_constraints, "critical,CA:FALSE"},
      {NID_key_usage, "critical,digitalSignature"},
      {NID_ext_key_usage, kind == LeafKind::kServer ? "serverAuth" : "clientAuth"},
      {NID_subject_key_identifier, "hash"},
      {NID_authority_key_identifier, "keyid:always"}};
  if (!sans.empty()) exts.push_back({NID_subject_alt_name, absl::StrJoin(sans, ",")});
  for (const auto& [nid, value] : exts) {
    if (absl::Status s = AddExtension(c, issuer, nid, value); !s.ok()) return s;
  }
  return Finish(c, key->get(), ca_key->get());
}

absl::Status WritePemFiles(const PemPair& pair, const std::string& cert_path,
                           const std::string& key_path) {
  // Both checked first, so a refused run leaves neither file behind.
  for (const std::string& path : {cert_path, key_path}) {
    struct stat st;
    if (lstat(path.c_str(), &st) == 0) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s already exists; refusing to overwrite it (move it away or choose another --out-*)",
          path));
    }
  }
  if (absl::Status s = WriteNewFile(key_path, pair.key_pem, 0600); !s.ok()) return s;
  if (absl::Status s = WriteNewFile(cert_path, pair.cert_pem, 0644); !s.ok()) {
    unlink(key_path.c_str());
    return s;
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<X509Ptr>> ParseCertificates(const std::string& pem,
                                                       const std::string& origin) {
  BioPtr bio = ReadBio(pem);
  std::vector<X509Ptr> certs;
  ERR_clear_error();
  while (X509* x = PEM_read_bio_X509(bio.get(), nullptr, NoPassphrase, nullptr)) {
    certs.emplace_back(x);
  }
  const unsigned long err = ERR_peek_last_error();
  const bool at_end = ERR_GET_LIB(err) == ERR_LIB_PEM && ERR_GET_REASON(err) == PEM_R_NO_START_LINE;
  if (err != 0 && !at_end) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s holds a PEM certificate block that does not parse (%s)", origin, OpenSslErrors()));
  }
  ERR_clear_error();
  if (certs.empty()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s is not a PEM certificate file: it has no '-----BEGIN CERTIFICATE-----' block", origin));
  }
  return certs;
}

absl::StatusOr<EvpPkeyPtr> ParsePrivateKey(const std::string& pem, const std::string& origin) {
  if (pem.find("ENCRYPTED") != std::string::npos) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s is an encrypted private key; rubid cannot ask for a passphrase, so decrypt it "
        "(openssl pkey -in KEY -out NEW_KEY) and keep it mode 0600",
        origin));
  }
  BioPtr bio = ReadBio(pem);
  ERR_clear_error();
  EvpPkeyPtr key(PEM_read_bio_PrivateKey(bio.get(), nullptr, NoPassphrase, nullptr));
  if (!key) {
    const std::string detail = OpenSslErrors();
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s is not a PEM private key: it has no parsable '-----BEGIN PRIVATE KEY-----' (or EC/RSA "
        "PRIVATE KEY) block (%s)",
        origin, detail));
  }
  return key;
}

std::string FormatAsn1Time(const ASN1_TIME* t) {
  struct tm tm {};
  if (t == nullptr || ASN1_TIME_to_tm(t, &tm) != 1) return "(unreadable time)";
  char buf[64];
  std::strftime(buf, sizeof(buf), "%Y-%m-%d %H:%M:%S UTC", &tm);
  return buf;
}

std::vector<std::string> SubjectAltNames(X509* cert) {
  std::vector<std::string> out;
  auto* names =
      static_cast<GENERAL_NAMES*>(X509_get_ext_d2i(cert, NID_subject_alt_name, nullptr, nullptr));
  if (names == nullptr) return out;
  for (int i = 0; i < sk_GENERAL_NAME_num(names); ++i) {
    const GENERAL_NAME* gn = sk_GENERAL_NAME_value(names, i);
    if (gn->type == GEN_DNS) {
      const ASN1_IA5STRING* s = gn->d.dNSName;
      out.push_back(
          absl::StrCat("DNS:", std::string(reinterpret_cast<const char*>(ASN1_STRING_get0_data(s)),
                                           static_cast<size_t>(ASN1_STRING_length(s)))));
    } else if (gn->type == GEN_IPADD) {
      const ASN1_OCTET_STRING* ip = gn->d.iPAddress;
      char buf[INET6_ADDRSTRLEN] = {};
      const int len = ASN1_STRING_length(ip);
      const int family = len == 4 ? AF_INET : len == 16 ? AF_INET6 : -1;
      if (family > 0 && inet_ntop(family, ASN1_STRING_get0_data(ip), buf, sizeof(buf))) {
        out.push_back(absl::StrCat("IP:", buf));
      }
    }
  }
  GENERAL_NAMES_free(names);
  return out;
}

}  // namespace rubi::server
