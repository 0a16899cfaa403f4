// Helpers for the TLS tests: a CA, a server certificate it signs and a
// client certificate it signs, made with server/tls_certs.h and written as
// PEM files into a test's temporary directory.
#ifndef RUBI_TESTS_SERVER_TLS_TEST_UTIL_H_
#define RUBI_TESTS_SERVER_TLS_TEST_UTIL_H_

#include <filesystem>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "server/tls_certs.h"

namespace rubi::testing {

struct TlsPaths {
  std::string cert, key;
};

// Writes `pair` as <dir>/<stem>.crt and <dir>/<stem>.key.
inline TlsPaths WritePair(const std::filesystem::path& dir, const std::string& stem,
                          const server::PemPair& pair) {
  TlsPaths p{(dir / (stem + ".crt")).string(), (dir / (stem + ".key")).string()};
  absl::Status s = server::WritePemFiles(pair, p.cert, p.key);
  EXPECT_TRUE(s.ok()) << s;
  return p;
}

// A CA named `name`; fails the test (and returns empty PEM) on error.
inline server::PemPair TestCa(const std::string& name) {
  server::CertSpec spec;
  spec.common_name = name;
  auto ca = server::MakeCa(spec);
  EXPECT_TRUE(ca.ok()) << ca.status();
  return ca.ok() ? *ca : server::PemPair();
}

inline server::PemPair TestLeaf(server::LeafKind kind, const std::string& name,
                                const std::vector<std::string>& hosts, const server::PemPair& ca) {
  server::CertSpec spec;
  spec.common_name = name;
  spec.hosts = hosts;
  auto leaf = server::MakeLeaf(kind, spec, ca);
  EXPECT_TRUE(leaf.ok()) << leaf.status();
  return leaf.ok() ? *leaf : server::PemPair();
}

}  // namespace rubi::testing

#endif  // RUBI_TESTS_SERVER_TLS_TEST_UTIL_H_
