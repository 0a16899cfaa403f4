// Store backends for tests: the same suite runs against the embedded SQLite
// file and a real PostgreSQL 15 that the test process starts itself
// (tests/support/postgres_server.h), once per test binary, on 127.0.0.1 and
// a free port, stopped at exit.
//
// A PostgreSQL that cannot be started fails the test (CI has
// postgresql-15); set RUBI_SKIP_POSTGRES=1 to leave the postgres cases out
// explicitly (docs/testing.md).
#ifndef RUBI_TESTS_SUPPORT_STORE_BACKENDS_H_
#define RUBI_TESTS_SUPPORT_STORE_BACKENDS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/store/store.h"

namespace rubi::testing {

class PostgresServer;

// "sqlite", and "postgres" unless RUBI_SKIP_POSTGRES=1.
std::vector<std::string> StoreBackendsUnderTest();

// The process's PostgreSQL server, started on first use.
absl::StatusOr<PostgresServer*> SharedPostgres();

// Options for a new, empty store of `backend`: a fresh SQLite file in a
// temporary directory, or a fresh PostgreSQL database on the shared server.
// `tag` makes the name readable in logs.
absl::StatusOr<server::StoreOptions> FreshStoreOptions(const std::string& backend,
                                                       const std::string& tag);

// Runs `sql` directly on the store's database (SQLite file or PostgreSQL
// database), outside the store: tests that tamper with a schema or check
// what is on disk.
absl::Status ExecRawSql(const server::StoreOptions& options, const std::string& sql);
// The first column of the first row of `sql`, as an integer.
absl::StatusOr<int64_t> QueryRawInt(const server::StoreOptions& options, const std::string& sql);

// rubid flags selecting the same store (--store / --store-backend,
// --postgres-dsn, --postgres-password-file).
std::vector<std::string> RubidStoreFlags(const server::StoreOptions& options);

}  // namespace rubi::testing

#endif  // RUBI_TESTS_SUPPORT_STORE_BACKENDS_H_
