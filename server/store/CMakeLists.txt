# rubi_store: rubid's persistent state behind one interface (store.h), with
# the embedded SQLite backend and the PostgreSQL backend (libpqxx). No gRPC.
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(PQXX REQUIRED IMPORTED_TARGET libpqxx)
add_library(rubi_store STATIC
  store.cc
  sighting_writer.cc
  sqlite_store.cc
  sqlite_store_sightings.cc
  sqlite_store_unknown.cc
  sqlite_store_activities.cc
  sqlite_store_lifecycle.cc
  postgres_store.cc
  postgres_store_sightings.cc
  postgres_store_activities.cc
  postgres_store_lifecycle.cc)
target_include_directories(rubi_store PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_store PUBLIC
  rubi_analytics
  SQLite::SQLite3
  PkgConfig::PQXX pq
  absl::flat_hash_map absl::synchronization absl::time absl::status absl::statusor
  absl::strings absl::str_format
  Threads::Threads)
