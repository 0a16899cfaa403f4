#include "tests/support/store_backends.h"

#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "tests/support/postgres_server.h"
#include "tests/support/process_util.h"

namespace rubi::testing {
namespace {

namespace fs = std::filesystem;

// Lower-case letters, digits and '_' only: a valid unquoted database name.
std::string Identifier(const std::string& tag) {
  std::string out;
  for (char c : tag) {
    out.push_back(std::isalnum(static_cast<unsigned char>(c))
                      ? static_cast<char>(std::tolower(static_cast<unsigned char>(c)))
                      : '_');
  }
  return out.substr(0, 40);
}

// The database name in a dsn made by PostgresServer::dsn ("... dbname=X ...").
std::string DbName(const std::string& dsn) {
  const size_t at = dsn.find("dbname=");
  if (at == std::string::npos) return "";
  const size_t from = at + 7, to = dsn.find(' ', from);
  return dsn.substr(from, to == std::string::npos ? std::string::npos : to - from);
}

absl::Status SqliteExec(const std::string& path, const std::string& sql, int64_t* first) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : "cannot open";
    sqlite3_close(db);
    return absl::InternalError(absl::StrCat(path, ": ", msg));
  }
  absl::Status status;
  if (first == nullptr) {
    char* err = nullptr;
    if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
      status = absl::InternalError(absl::StrCat(sql, ": ", err ? err : "error"));
    }
    sqlite3_free(err);
  } else {
    sqlite3_stmt* q = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &q, nullptr) != SQLITE_OK ||
        sqlite3_step(q) != SQLITE_ROW) {
      status = absl::InternalError(absl::StrCat(sql, ": ", sqlite3_errmsg(db)));
    } else {
      *first = sqlite3_column_int64(q, 0);
    }
    sqlite3_finalize(q);
  }
  sqlite3_close(db);
  return status;
}

}  // namespace

std::vector<std::string> StoreBackendsUnderTest() {
  if (PostgresTestsDisabled()) return {"sqlite"};
  return {"sqlite", "postgres"};
}

absl::StatusOr<PostgresServer*> SharedPostgres() {
  static absl::Mutex mu;
  // Deliberately leaked until exit: the destructor of a static would run
  // after gtest's; an atexit hook stops the server instead.
  static PostgresServer* server = nullptr;
  absl::MutexLock lock(&mu);
  if (server != nullptr) return server;
  auto started = PostgresServer::Start();
  if (!started.ok()) {
    return absl::Status(
        started.status().code(),
        absl::StrCat("cannot start the test PostgreSQL (set RUBI_SKIP_POSTGRES=1 to leave the "
                     "PostgreSQL cases out): ",
                     started.status().message()));
  }
  server = started->release();
  std::atexit([] { delete server; });
  return server;
}

absl::StatusOr<server::StoreOptions> FreshStoreOptions(const std::string& backend,
                                                       const std::string& tag) {
  static std::atomic<int> counter{0};
  const std::string name = absl::StrCat("t", getpid(), "_", counter++, "_", Identifier(tag));
  server::StoreOptions options;
  options.backend = backend;
  if (backend == "sqlite") {
    // mkdtemp: always a new directory (a pid-based name could meet a store
    // left by an earlier process with the same pid); removed at exit.
    std::string dir =
        (fs::temp_directory_path() / absl::StrCat("rubi-store-", name, "-XXXXXX")).string();
    if (mkdtemp(dir.data()) == nullptr) return ErrnoError("mkdtemp " + dir);
    static absl::Mutex mu(absl::kConstInit);
    static std::vector<std::string>* made = [] {
      auto* dirs = new std::vector<std::string>;
      std::atexit([] {
        absl::MutexLock lock(&mu);
        for (const std::string& d : *made) {
          std::error_code ec;
          fs::remove_all(d, ec);
        }
      });
      return dirs;
    }();
    {
      absl::MutexLock lock(&mu);
      made->push_back(dir);
    }
    options.sqlite_path = (fs::path(dir) / "rubi.db").string();
    return options;
  }
  if (backend != "postgres") return absl::InvalidArgumentError("unknown backend " + backend);
  auto pg = SharedPostgres();
  if (!pg.ok()) return pg.status();
  if (absl::Status s = (*pg)->CreateDatabase(name); !s.ok()) return s;
  options.postgres_dsn = (*pg)->dsn(name);
  options.postgres_password_file = (*pg)->password_file();
  return options;
}

absl::Status ExecRawSql(const server::StoreOptions& options, const std::string& sql) {
  if (options.backend == "sqlite") return SqliteExec(options.sqlite_path, sql, nullptr);
  auto pg = SharedPostgres();
  if (!pg.ok()) return pg.status();
  auto r = (*pg)->Execute(DbName(options.postgres_dsn), sql);
  return r.status();
}

absl::StatusOr<int64_t> QueryRawInt(const server::StoreOptions& options, const std::string& sql) {
  if (options.backend == "sqlite") {
    int64_t n = 0;
    if (absl::Status s = SqliteExec(options.sqlite_path, sql, &n); !s.ok()) return s;
    return n;
  }
  auto pg = SharedPostgres();
  if (!pg.ok()) return pg.status();
  auto rows = (*pg)->Execute(DbName(options.postgres_dsn), sql);
  if (!rows.ok()) return rows.status();
  int64_t n = 0;
  if (rows->empty() || rows->front().empty() || !absl::SimpleAtoi(rows->front().front(), &n)) {
    return absl::InternalError(absl::StrCat(sql, ": no integer in the first row"));
  }
  return n;
}

std::vector<std::string> RubidStoreFlags(const server::StoreOptions& options) {
  if (options.backend == "sqlite") return {"--store", options.sqlite_path};
  return {"--store-backend",          "postgres",
          "--postgres-dsn",           options.postgres_dsn,
          "--postgres-password-file", options.postgres_password_file};
}

}  // namespace rubi::testing
