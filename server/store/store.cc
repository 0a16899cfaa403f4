#include "server/store/store.h"

#include <algorithm>

#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/store/postgres_store.h"
#include "server/store/sqlite_store.h"

namespace rubi::server {
namespace {

absl::StatusOr<int64_t> ParseId(std::string_view s, std::string_view prefix, std::string_view field,
                                std::string_view what) {
  int64_t id = 0;
  if (s.substr(0, prefix.size()) != prefix ||
      !absl::SimpleAtoi(absl::string_view(s.data() + prefix.size(), s.size() - prefix.size()),
                        &id) ||
      id <= 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s \"%s\" is not %s id (%s<number>)", field,
        absl::CHexEscape(absl::string_view(s.data(), std::min<size_t>(s.size(), 64))), what,
        prefix));
  }
  return id;
}

}  // namespace

std::string PersonIdString(int64_t id) { return absl::StrCat("p_", id); }
std::string SightingIdString(int64_t id) { return absl::StrCat("s_", id); }
std::string ActivityIdString(int64_t id) { return absl::StrCat("a_", id); }
absl::StatusOr<int64_t> ParsePersonId(std::string_view s, std::string_view field) {
  return ParseId(s, "p_", field, "a person");
}
absl::StatusOr<int64_t> ParseSightingId(std::string_view s, std::string_view field) {
  return ParseId(s, "s_", field, "a sighting");
}
absl::StatusOr<int64_t> ParseActivityId(std::string_view s, std::string_view field) {
  return ParseId(s, "a_", field, "an activity");
}
std::string TrackIdString(int64_t id) { return absl::StrCat("t_", id); }
absl::StatusOr<int64_t> ParseTrackId(std::string_view s, std::string_view field) {
  auto id = ParseId(s, "t_", field, "a track");
  if (id.ok() && *id >= (int64_t{1} << 62)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s \"%s\" is not a track id (t_<number below 2^62>)", field,
        absl::CHexEscape(absl::string_view(s.data(), std::min<size_t>(s.size(), 64)))));
  }
  return id;
}

absl::Status UnknownClassroomError(std::string_view classroom) {
  return absl::NotFoundError(absl::StrCat(
      "classroom '", absl::CHexEscape(absl::string_view(classroom.data(), classroom.size())),
      "' is unknown: nobody is enrolled and no activity was recorded there"));
}

absl::Status SightingNotFoundError(int64_t sighting_id) {
  return absl::NotFoundError(
      absl::StrFormat("sighting %s does not exist (or was deleted with its person)",
                      SightingIdString(sighting_id)));
}

absl::Status TrackNotFoundError(int64_t track_id) {
  return absl::NotFoundError(absl::StrFormat(
      "track %s has no stored sighting (unknown track, or its sightings were deleted or "
      "purged)",
      TrackIdString(track_id)));
}

absl::Status PersonDeletedMeanwhileError(int64_t person_id) {
  return absl::FailedPreconditionError(absl::StrFormat(
      "person %s was deleted while the frame was analysed; the frame's sightings were not "
      "stored (send the frame again)",
      PersonIdString(person_id)));
}

std::string AppendPurgeCounts(const std::string& details, const PurgeCounts& c) {
  return absl::StrFormat(
      "%s%ssightings=%d thumbnails=%d unknown_faces=%d people=%d features=%d activities=%d "
      "presence_rows=%d",
      details, details.empty() ? "" : " ", c.sightings, c.thumbnails, c.unknown_faces, c.people,
      c.features, c.activities, c.presence_rows);
}

absl::Status NothingStoredAboutClassroomError(std::string_view classroom) {
  return absl::NotFoundError(
      absl::StrCat("nothing is stored about classroom '",
                   absl::CHexEscape(absl::string_view(classroom.data(), classroom.size())),
                   "': no people, activities or sightings (already purged, or a typo)"));
}

int64_t StoreMicros(absl::Time t) {
  if (t == absl::InfinitePast()) return -(int64_t{1} << 62);
  if (t == absl::InfiniteFuture()) return int64_t{1} << 62;
  return absl::ToUnixMicros(t);
}

Store::~Store() = default;

void Store::StartWriter(SightingWriter::CommitFn commit, SightingWriterOptions options) {
  writer_ = std::make_unique<SightingWriter>(std::move(commit), options);
}

void Store::StopWriter() { writer_.reset(); }

absl::StatusOr<std::vector<int64_t>> Store::AddSightings(
    const std::vector<SightingRecord>& sightings) {
  return writer_->Write(sightings);
}

void Store::AddSightingsAsync(std::vector<SightingRecord> sightings, SightingWriter::Done done,
                              SightingWriter::Admit admit) {
  writer_->Submit(std::move(sightings), std::move(done), std::move(admit));
}

int64_t Store::sighting_batches() const { return writer_ ? writer_->batches() : 0; }

absl::StatusOr<std::unique_ptr<Store>> OpenStore(const StoreOptions& options) {
  if (options.backend == "sqlite") return SqliteStore::Open(options);
  if (options.backend == "postgres") return PostgresStore::Open(options);
  return absl::InvalidArgumentError(absl::StrFormat(
      "store.backend \"%s\" is not sqlite or postgres", absl::CHexEscape(options.backend)));
}

}  // namespace rubi::server
