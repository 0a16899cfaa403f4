// LifecycleEngine: the transport-independent body of rubi.v1.Admin
// (admin.proto; docs/data-lifecycle.md) and of the scheduled retention purge
// RubidServer runs every retention.purge_interval_seconds. No gRPC in it:
// AdminService calls it from the query pool after admitting an admin.
//
// Contract:
// - Retention: PurgeExpired removes sightings captured more than
//   retention.sightings_days ago (with their descriptors and thumbnails),
//   clears thumbnails older than retention.thumbnail_days and deletes
//   unknown-face descriptors older than retention.unknown_descriptor_days
//   (all of them when faces.cluster_unknown is off); 0 days keeps that kind
//   forever. "Now" is the injected Clock's. Counted in
//   rubi_purged_rows_total{what}.
// - PurgeClassroom: INVALID_ARGUMENT (empty or over 128 bytes, confirm not
//   set), NOT_FOUND (nothing stored about it); else everything about it in
//   one transaction, then the identity caches are refreshed
//   (on_enrolment_changed).
// - ExportPerson: a JSON document (schema "rubi.person-export.v1",
//   docs/data-lifecycle.md) of at most max_export_bytes; a longer history is
//   split into parts at sighting boundaries (complete = false and
//   next_after_sighting_id).
// - ListAuditLog: limit 0 = 100, above 1000 INVALID_ARGUMENT.
// - Audit: every purge, export, deletion, relabel and cluster label is one
//   audit_log row (the credential's name, "retention" for the scheduled
//   purge), written in the transaction of the change (an export: after it
//   was read), and one spdlog info line with every client-supplied value
//   escaped (absl::CHexEscape); never a name.
// Thread-safe.
#ifndef RUBI_SERVER_LIFECYCLE_ENGINE_H_
#define RUBI_SERVER_LIFECYCLE_ENGINE_H_

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "rubi/v1/admin.pb.h"
#include "server/caller.h"
#include "server/clock.h"
#include "server/metrics.h"
#include "server/store/store.h"

namespace rubi::server {

struct RetentionOptions {
  // Zero keeps that kind forever.
  absl::Duration sightings = absl::Hours(24 * 365);
  absl::Duration thumbnails = absl::Hours(24 * 30);
  absl::Duration unknown_descriptors = absl::Hours(24 * 14);
  // faces.cluster_unknown: off, no unknown descriptor may be kept at all.
  bool cluster_unknown = false;
};

struct LifecycleOptions {
  RetentionOptions retention;
  // Upper bound of one ExportPerson part's JSON (below grpc.max_message_bytes).
  size_t max_export_bytes = 4 << 20;
  // Called after a purge removed people or features (identity caches).
  std::function<void()> on_enrolment_changed;
};

// The audit entry's log line (info): "audit: <actor> <action> <target> <details>",
// each value CHexEscaped.
void LogAudit(const AuditEntry& entry);
// An entry stamped with `clock`'s now.
AuditEntry MakeAudit(const Clock& clock, std::string_view actor, std::string_view action,
                     std::string_view target, std::string_view details);

// The actor of the scheduled purge.
inline constexpr char kRetentionActor[] = "retention";

class LifecycleEngine {
 public:
  LifecycleEngine(Store* store, Metrics* metrics, const Clock* clock, LifecycleOptions options);

  // The retention purge now, audited as `actor`; `scheduled` writes the audit
  // entry only when something was purged.
  absl::StatusOr<PurgeCounts> RunRetention(std::string_view actor, bool scheduled,
                                           v1::PurgeResponse* out = nullptr);

  absl::Status PurgeExpired(const Caller& caller, const v1::PurgeExpiredRequest& req,
                            v1::PurgeResponse* out);
  absl::Status PurgeClassroom(const Caller& caller, const v1::PurgeClassroomRequest& req,
                              v1::PurgeResponse* out);
  absl::Status ExportPerson(const Caller& caller, const v1::ExportPersonRequest& req,
                            v1::ExportPersonResponse* out);
  absl::Status ListAuditLog(const Caller& caller, const v1::ListAuditLogRequest& req,
                            v1::ListAuditLogResponse* out);

 private:
  void CountPurged(const PurgeCounts& counts);

  Store* store_;
  Metrics* metrics_;
  const Clock* clock_;
  LifecycleOptions options_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_LIFECYCLE_ENGINE_H_
