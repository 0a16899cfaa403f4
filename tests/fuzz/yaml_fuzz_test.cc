// Fuzzing rubid's YAML readers: the configuration (server/config.h
// ParseConfigYaml, then ValidateConfig on what parsed) and the credentials
// file (server/auth.h ParseCredentials). Inputs are mutated from
// server/rubid.example.yaml and small credential lists, line by line
// (values replaced by boundary scalars, tags, anchors, aliases, flow
// collections; keys duplicated, lines moved, indentation changed) and byte by
// byte, plus deeply nested documents. Property: OK or INVALID_ARGUMENT whose
// message starts with the origin (the file name) - never an escaping
// exception, crash or hang.
#include <fstream>
#include <iterator>

#include "absl/strings/str_split.h"
#include "gtest/gtest.h"
#include "server/auth.h"
#include "server/config.h"
#include "server/credential.h"
#include "tests/fuzz/fuzz_util.h"

namespace rubi::fuzz {
namespace {

using absl::StatusCode;

std::string ExampleConfig() {
  std::ifstream in(std::string(RUBI_SOURCE_DIR) + "/server/rubid.example.yaml");
  std::string s(std::istreambuf_iterator<char>(in), {});
  EXPECT_FALSE(s.empty()) << "server/rubid.example.yaml not found under " << RUBI_SOURCE_DIR;
  return s;
}

const std::vector<std::string>& ConfigSeeds() {
  static const std::vector<std::string> seeds = {
      ExampleConfig(),
      "listen: 127.0.0.1:0\nmodels: [/tmp/m]\nepisodes: {capacity: 5, idle_timeout_seconds: 1.5}\n",
      "faces:\n  enabled: false\n  max_pixels: 1024\nstore:\n  path: \":memory:\"\n", "",
      "# only a comment\n"};
  return seeds;
}

std::string CredentialLine(const std::string& name, const std::string& role, char hex) {
  return "- name: " + name + "\n  role: " + role + "\n  token_sha256: " + std::string(64, hex) +
         "\n";
}

const std::vector<std::string>& CredentialSeeds() {
  static const std::vector<std::string> seeds = {
      CredentialLine("robot-1", "robot", 'a') + CredentialLine("ms-lee", "teacher", 'b') +
          CredentialLine("ops", "admin", 'c'),
      "- {name: r, role: robot, token_sha256: " + std::string(64, 'f') + "}\n",
      CredentialLine("robot-1", "robot", '0')};
  return seeds;
}

// Scalars and structures that break naive conversions.
const std::vector<std::string> kValues = {
    "-1",
    "0",
    "1e400",
    "-1e400",
    ".nan",
    ".inf",
    "-.inf",
    "~",
    "null",
    "[]",
    "{}",
    "[1, [2, [3]]]",
    "{a: {b: {c: d}}}",
    "99999999999999999999",
    "-9223372036854775809",
    "0x7fffffffffffffff",
    "0o777",
    "4.9e-324",
    "true",
    "yes",
    "''",
    "\"\\u0000\"",
    "\"\\xff\"",
    "!!binary AAAA",
    "!!int x",
    "!!float .nan",
    "!custom tag",
    "&anchor value",
    "*anchor",
    "*undefined_alias",
    "|\n  block\n  text",
    ">-\n  folded",
    "? complex\n: key",
    "\"unterminated",
    "'unterminated",
    "[unterminated",
    "{unterminated: ",
    "%YAML 1.2",
    "---",
    "...",
    "- a\n- b",
    "\t",
    "\xef\xbb\xbf",
    "\xff\xfe",
};

const std::vector<std::string> kKeys = {
    "listen",       "models",  "episodes", "capacity", "faces",  "enabled",
    "max_pixels",   "auth",    "tls",      "grpc",     "name",   "role",
    "token_sha256", "store",   "path",     "<<",       "[a, b]", "{k: v}",
    "? [x]",        "unknown", "",         "\"\"",     "&k key", "*k"};

// Replaces, duplicates, deletes, moves or re-indents lines and values.
std::string MutateYamlLines(std::mt19937_64& rng, const std::string& doc) {
  std::vector<std::string> lines = absl::StrSplit(doc, '\n');
  const int ops = 1 + static_cast<int>(Below(rng, 3));
  for (int op = 0; op < ops && !lines.empty(); ++op) {
    const size_t i = Below(rng, lines.size());
    std::string& line = lines[i];
    switch (Below(rng, 7)) {
      case 0: {  // replace the value
        const size_t colon = line.find(": ");
        if (colon != std::string::npos) {
          line = line.substr(0, colon + 2) + Pick(rng, kValues);
        } else {
          line += ": " + Pick(rng, kValues);
        }
        break;
      }
      case 1: {  // replace the key
        const size_t colon = line.find(':');
        const size_t indent = line.find_first_not_of(" -");
        if (colon != std::string::npos && indent != std::string::npos && indent < colon) {
          line = line.substr(0, indent) + Pick(rng, kKeys) + line.substr(colon);
        }
        break;
      }
      case 2:  // duplicate (duplicate keys)
        lines.insert(lines.begin() + static_cast<long>(i), line);
        break;
      case 3:  // delete
        lines.erase(lines.begin() + static_cast<long>(i));
        break;
      case 4:  // re-indent
        if (Coin(rng)) {
          line = std::string(1 + Below(rng, 6), Coin(rng, 0.8) ? ' ' : '\t') + line;
        } else {
          line.erase(0, std::min(line.size(), Below(rng, 4)));
        }
        break;
      case 5: {  // move
        std::string moved = line;
        lines.erase(lines.begin() + static_cast<long>(i));
        lines.insert(lines.begin() + static_cast<long>(Below(rng, lines.size() + 1)), moved);
        break;
      }
      default:  // a whole new entry
        lines.insert(
            lines.begin() + static_cast<long>(i),
            std::string(2 * Below(rng, 3), ' ') + Pick(rng, kKeys) + ": " + Pick(rng, kValues));
        break;
    }
  }
  return absl::StrJoin(lines, "\n");
}

// Documents the line mutator cannot reach: deep nesting and alias fan-out.
std::string Pathological(std::mt19937_64& rng) {
  const size_t depth = Coin(rng) ? 100 + Below(rng, 400) : 5000 + Below(rng, 20000);
  switch (Below(rng, 4)) {
    case 0:
      return std::string(depth, '[') + std::string(Coin(rng) ? depth : depth / 2, ']');
    case 1: {
      std::string s;
      for (size_t d = 0; d < depth; ++d) s += "{a: ";
      return s + "b" + std::string(depth, '}');
    }
    case 2: {
      std::string s;
      for (size_t d = 0; d < std::min<size_t>(depth, 2000); ++d) {
        s += std::string(d, ' ') + "- \n";
      }
      return s;
    }
    default: {
      // a: &a0 [x, x], b: &a1 [*a0, *a0], ... (exponential if expanded)
      std::string s = "l0: &a0 [x, x]\n";
      for (int d = 1; d < 24; ++d) {
        s += absl::StrCat("l", d, ": &a", d, " [*a", d - 1, ", *a", d - 1, "]\n");
      }
      return s + "models: *a23\n";
    }
  }
}

std::string NextDocument(std::mt19937_64& rng, const std::vector<std::string>& seeds) {
  switch (Below(rng, 10)) {
    case 0:
      return Pathological(rng);
    case 1:
    case 2:
    case 3:
      return MutateBytes(rng, Pick(rng, seeds), seeds, kValues);
    default:
      return MutateYamlLines(rng, Pick(rng, seeds));
  }
}

bool StartsWithOrigin(const absl::Status& s, const std::string& origin) {
  return s.ok() || s.message().substr(0, origin.size()) == origin;
}

TEST(YamlFuzz, SeedsParse) {
  for (const std::string& doc : ConfigSeeds()) {
    EXPECT_TRUE(server::ParseConfigYaml(doc, "seed.yaml").ok()) << doc;
  }
  for (const std::string& doc : CredentialSeeds()) {
    EXPECT_TRUE(server::ParseCredentials(doc, "creds.yaml").ok()) << doc;
  }
}

TEST(YamlFuzz, MutatedConfigs) {
  const std::string origin = "/etc/rubi/rubid.yaml";
  ForEachIteration(Params(1500), [&](int, std::mt19937_64& rng) {
    const std::string doc = NextDocument(rng, ConfigSeeds());
    absl::StatusOr<server::Config> c = server::ParseConfigYaml(doc, origin);
    ASSERT_TRUE(StatusAllowed(c.status(), {StatusCode::kInvalidArgument})) << doc;
    EXPECT_TRUE(StartsWithOrigin(c.status(), origin)) << c.status();
    if (c.ok()) {
      absl::Status v = server::ValidateConfig(*c);
      ASSERT_TRUE(StatusAllowed(v, {StatusCode::kInvalidArgument})) << doc;
    }
  });
}

TEST(YamlFuzz, MutatedCredentials) {
  const std::string origin = "/etc/rubi/credentials.yaml";
  ForEachIteration(Params(1500), [&](int, std::mt19937_64& rng) {
    const std::string doc = NextDocument(rng, CredentialSeeds());
    absl::StatusOr<std::vector<server::Credential>> c = server::ParseCredentials(doc, origin);
    ASSERT_TRUE(StatusAllowed(c.status(), {StatusCode::kInvalidArgument})) << doc;
    EXPECT_TRUE(StartsWithOrigin(c.status(), origin)) << c.status();
    if (c.ok()) {
      EXPECT_FALSE(c->empty());
    }
  });
}

// Regression: a credentials entry whose key is itself a collection made
// yaml-cpp's as<std::string>() throw out of ParseCredentials (std::terminate
// in rubid at startup) instead of an INVALID_ARGUMENT naming the entry.
TEST(YamlFuzz, CredentialEntryWithACollectionAsKey) {
  for (const std::string doc :
       {"- {[a, b]: robot}\n", "- ? [x]\n  : y\n", "- {{k: v}: 1, name: n}\n"}) {
    absl::StatusOr<std::vector<server::Credential>> c = server::ParseCredentials(doc, "c.yaml");
    EXPECT_EQ(c.status().code(), StatusCode::kInvalidArgument) << doc << c.status();
    EXPECT_NE(c.status().message().find("c.yaml: entry 1"), std::string::npos) << c.status();
  }
}

}  // namespace
}  // namespace rubi::fuzz
