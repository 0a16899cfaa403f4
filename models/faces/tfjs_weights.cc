#include "models/faces/tfjs_weights.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "nlohmann/json.hpp"

namespace rubi::faces {
namespace {

using json = nlohmann::json;

absl::StatusOr<std::string> ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open ", path.string()));
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return absl::DataLossError(absl::StrCat("error reading ", path.string()));
  return bytes;
}

float HalfToFloat(uint16_t h) {
  const uint32_t sign = (h >> 15) & 1u;
  const uint32_t exp = (h >> 10) & 0x1fu;
  const uint32_t mant = h & 0x3ffu;
  float magnitude;
  if (exp == 0) {
    magnitude = std::ldexp(static_cast<float>(mant), -24);  // subnormal
  } else if (exp == 31) {
    magnitude = mant == 0 ? INFINITY : NAN;
  } else {
    magnitude = std::ldexp(static_cast<float>(mant | 0x400u), static_cast<int>(exp) - 25);
  }
  return sign ? -magnitude : magnitude;
}

template <typename T>
T ReadUnaligned(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));  // later tensors are not aligned after uint8 ones
  return v;
}

struct Encoding {
  std::string kind;  // float32 | int32 | uint8 | uint16 | float16
  size_t bytes_per_value = 4;
  double scale = 1.0;
  double min = 0.0;
};

absl::StatusOr<Encoding> ParseEncoding(const json& w, const std::string& where) {
  Encoding e;
  const std::string dtype = w.value("dtype", "float32");
  if (w.contains("quantization") && !w["quantization"].is_null()) {
    const json& q = w["quantization"];
    e.kind = q.value("dtype", "");
    if (e.kind == "uint8" || e.kind == "uint16") {
      if (!q.contains("scale") || !q.contains("min")) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": ", e.kind, " quantisation without scale/min"));
      }
      e.scale = q["scale"].get<double>();
      e.min = q["min"].get<double>();
      e.bytes_per_value = e.kind == "uint8" ? 1 : 2;
    } else if (e.kind == "float16") {
      e.bytes_per_value = 2;
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": unsupported quantization dtype '", e.kind, "'"));
    }
    return e;
  }
  if (dtype == "float32" || dtype == "int32") {
    e.kind = dtype;
  } else if (dtype == "float16") {
    e.kind = "float16";
    e.bytes_per_value = 2;
  } else {
    return absl::InvalidArgumentError(absl::StrCat(where, ": unsupported dtype '", dtype, "'"));
  }
  return e;
}

float Decode(const Encoding& e, const char* p) {
  if (e.kind == "float32") return ReadUnaligned<float>(p);
  if (e.kind == "int32") return static_cast<float>(ReadUnaligned<int32_t>(p));
  if (e.kind == "float16") return HalfToFloat(ReadUnaligned<uint16_t>(p));
  const double q = e.kind == "uint8" ? static_cast<double>(static_cast<uint8_t>(*p))
                                     : static_cast<double>(ReadUnaligned<uint16_t>(p));
  return static_cast<float>(q * e.scale + e.min);
}

absl::Status LoadGroup(const json& group, const std::filesystem::path& dir,
                       const std::string& manifest,
                       std::map<std::string, TfjsTensor, std::less<>>& out) {
  if (!group.is_object() || !group.contains("paths") || !group.contains("weights") ||
      !group["paths"].is_array() || !group["weights"].is_array()) {
    return absl::InvalidArgumentError(
        absl::StrCat(manifest, ": each group needs 'paths' and 'weights' arrays"));
  }
  std::string bytes;
  std::vector<std::string> shard_names;
  for (const json& p : group["paths"]) {
    const std::string name = p.get<std::string>();
    auto shard = ReadFile(dir / name);
    if (!shard.ok()) return shard.status();
    bytes += *shard;
    shard_names.push_back((dir / name).string());
  }
  const std::string shards = absl::StrJoin(shard_names, " + ");
  size_t offset = 0;
  for (const json& w : group["weights"]) {
    const std::string name = w.value("name", "");
    const std::string where = absl::StrCat(manifest, " tensor '", name, "'");
    if (name.empty()) return absl::InvalidArgumentError(absl::StrCat(manifest, ": unnamed tensor"));
    auto enc = ParseEncoding(w, where);
    if (!enc.ok()) return enc.status();
    TfjsTensor t;
    size_t count = 1;
    for (const json& d : w.at("shape")) {
      const int extent = d.get<int>();
      if (extent < 0) return absl::InvalidArgumentError(absl::StrCat(where, ": negative extent"));
      t.shape.push_back(extent);
      count *= static_cast<size_t>(extent);
    }
    const size_t need = count * enc->bytes_per_value;
    if (offset + need > bytes.size()) {
      return absl::DataLossError(absl::StrCat(where, " ", ShapeString(t.shape), " needs bytes [",
                                              offset, ", ", offset + need, ") but ", shards,
                                              " hold only ", bytes.size()));
    }
    t.values.resize(count);
    for (size_t i = 0; i < count; ++i) {
      t.values[i] = Decode(*enc, bytes.data() + offset + i * enc->bytes_per_value);
    }
    offset += need;
    if (!out.emplace(name, std::move(t)).second) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": duplicate tensor name"));
    }
  }
  if (offset != bytes.size()) {
    return absl::DataLossError(absl::StrCat(manifest, ": tensors use ", offset, " bytes but ",
                                            shards, " hold ", bytes.size()));
  }
  return absl::OkStatus();
}

}  // namespace

std::string ShapeString(const std::vector<int>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ", "), "]");
}

absl::StatusOr<TfjsWeights> TfjsWeights::Load(const std::filesystem::path& manifest) {
  auto text = ReadFile(manifest);
  if (!text.ok()) return text.status();
  TfjsWeights weights;
  weights.manifest_path_ = manifest.string();
  try {
    const json doc = json::parse(*text);
    if (!doc.is_array()) {
      return absl::InvalidArgumentError(
          absl::StrCat(manifest.string(), ": expected a top-level JSON array of weight groups"));
    }
    for (const json& group : doc) {
      absl::Status s =
          LoadGroup(group, manifest.parent_path(), weights.manifest_path_, weights.tensors_);
      if (!s.ok()) return s;
    }
  } catch (const json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(manifest.string(), ": ", e.what()));
  }
  return weights;
}

absl::StatusOr<const TfjsTensor*> TfjsWeights::Get(std::string_view name,
                                                   const std::vector<int>& expected_shape) const {
  auto it = tensors_.find(name);
  if (it == tensors_.end()) {
    return absl::NotFoundError(absl::StrCat(manifest_path_, ": no tensor named '",
                                            std::string(name), "' (", tensors_.size(),
                                            " tensors present)"));
  }
  if (!expected_shape.empty()) {
    bool match = expected_shape.size() == it->second.shape.size();
    for (size_t i = 0; match && i < expected_shape.size(); ++i) {
      match = expected_shape[i] < 0 || expected_shape[i] == it->second.shape[i];
    }
    if (!match) {
      return absl::InvalidArgumentError(
          absl::StrCat(manifest_path_, ": tensor '", std::string(name), "' has shape ",
                       ShapeString(it->second.shape), ", expected ", ShapeString(expected_shape)));
    }
  }
  return &it->second;
}

}  // namespace rubi::faces
