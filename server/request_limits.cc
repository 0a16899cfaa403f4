#include "server/request_limits.h"

#include <string>
#include <string_view>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "google/protobuf/descriptor.pb.h"
#include "server/limits.h"

namespace rubi::server {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// String fields that hold a name (kMaxNameBytes); every other string is an id.
const absl::flat_hash_map<std::string, size_t>& NameFields() {
  static const auto* fields = new absl::flat_hash_map<std::string, size_t>{
      {"rubi.v1.EnrollPersonRequest.name", kMaxNameBytes},
      {"rubi.v1.NewPerson.name", kMaxNameBytes},
      {"rubi.v1.StartActivityRequest.name", kMaxNameBytes},
      {"rubi.v1.ListActivitiesRequest.name", kMaxNameBytes},
      {"rubi.v1.GetExpressionTimelineRequest.activity_name", kMaxNameBytes},
      {"rubi.v1.JudgeRanking.judge", kMaxNameBytes},
      {"rubi.v1.JudgeRanking.RanksEntry.key", kMaxNameBytes},
  };
  return *fields;
}

struct CountLimit {
  int64_t limit;
  std::string_view hint;
};

const absl::flat_hash_map<std::string, CountLimit>& CountFields() {
  static const auto* fields = new absl::flat_hash_map<std::string, CountLimit>{
      {"rubi.v1.EnrollPersonRequest.images",
       {kMaxEnrollImages, " per request (use AddImages for more)"}},
      {"rubi.v1.AddImagesRequest.images", {kMaxEnrollImages, " per request (send several)"}},
      {"rubi.v1.CompareWithRatingsRequest.judges", {kMaxJudges, ""}},
      {"rubi.v1.JudgeRanking.ranks", {kMaxRanksPerJudge, " activities per judge"}},
      {"rubi.v1.LabelClusterRequest.sighting_ids", {kMaxLabelSightings, ""}},
      {"rubi.v1.BeliefObservation.probabilities", {kMaxBeliefEntries, " (one per label)"}},
  };
  return *fields;
}

std::string FieldPath(const std::string& parent, const Message& message, const FieldDescriptor& f) {
  if (message.GetDescriptor()->options().map_entry()) {
    return absl::StrCat(parent, " ", f.name());  // "judges[0].ranks key"
  }
  return parent.empty() ? std::string(f.name()) : absl::StrCat(parent, ".", f.name());
}

// `path` is only built for a refusal (the common case allocates nothing).
template <typename Path>
absl::Status CheckString(const std::string& value, const FieldDescriptor& f, Path path) {
  auto limit = FieldLimit(f, /*count=*/false);
  if (!limit || value.size() <= static_cast<size_t>(*limit)) return absl::OkStatus();
  return CheckLength(value, path(), static_cast<size_t>(*limit));
}

absl::Status Check(const Message& message, const std::string& parent, int depth) {
  if (depth > 32) {
    return absl::InvalidArgumentError(absl::StrFormat("%s nests messages more than 32 deep",
                                                      parent.empty() ? "request" : parent));
  }
  const Reflection* r = message.GetReflection();
  std::vector<const FieldDescriptor*> fields;
  r->ListFields(message, &fields);
  std::string scratch;
  for (const FieldDescriptor* f : fields) {
    const auto path = [&] { return FieldPath(parent, message, *f); };
    if (f->is_repeated()) {
      const int n = r->FieldSize(message, f);
      const CountLimit* own = nullptr;
      if (auto it = CountFields().find(f->full_name()); it != CountFields().end()) {
        own = &it->second;
      }
      const int64_t limit = own ? own->limit : kMaxRepeatedDefault;
      if (n > limit) return CheckCount(n, path(), limit, own ? own->hint : "");
      if (f->cpp_type() == FieldDescriptor::CPPTYPE_STRING) {
        for (int i = 0; i < n; ++i) {
          const std::string& v = r->GetRepeatedStringReference(message, f, i, &scratch);
          if (absl::Status s =
                  CheckString(v, *f, [&] { return absl::StrCat(path(), "[", i, "]"); });
              !s.ok()) {
            return s;
          }
        }
      } else if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
        for (int i = 0; i < n; ++i) {
          const std::string element = f->is_map() ? path() : absl::StrCat(path(), "[", i, "]");
          if (absl::Status s = Check(r->GetRepeatedMessage(message, f, i), element, depth + 1);
              !s.ok()) {
            return s;
          }
        }
      }
      continue;
    }
    if (f->cpp_type() == FieldDescriptor::CPPTYPE_STRING) {
      if (absl::Status s = CheckString(r->GetStringReference(message, f, &scratch), *f, path);
          !s.ok()) {
        return s;
      }
    } else if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      if (absl::Status s = Check(r->GetMessage(message, f), path(), depth + 1); !s.ok()) return s;
    }
  }
  return absl::OkStatus();
}

}  // namespace

std::optional<int64_t> FieldLimit(const FieldDescriptor& field, bool count) {
  if (count) {
    if (!field.is_repeated()) return std::nullopt;
    if (auto it = CountFields().find(field.full_name()); it != CountFields().end()) {
      return it->second.limit;
    }
    return kMaxRepeatedDefault;
  }
  if (field.type() != FieldDescriptor::TYPE_STRING) return std::nullopt;  // bytes, scalars
  if (auto it = NameFields().find(field.full_name()); it != NameFields().end()) {
    return static_cast<int64_t>(it->second);
  }
  return static_cast<int64_t>(kMaxIdBytes);
}

absl::Status CheckRequestLimits(const Message& request) { return Check(request, "", 0); }

}  // namespace rubi::server
