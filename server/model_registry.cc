#include "server/model_registry.h"

#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace rubi::server {

absl::StatusOr<std::unique_ptr<ModelRegistry>> ModelRegistry::Load(
    const std::vector<std::filesystem::path>& dirs) {
  std::vector<std::shared_ptr<const aor::ObjectModel>> models;
  absl::flat_hash_map<std::string, std::filesystem::path> seen;
  for (const auto& dir : dirs) {
    auto model = aor::LoadObjectModel(dir);
    if (!model.ok()) {
      return absl::Status(model.status().code(),
                          absl::StrFormat("loading object model directory %s: %s", dir.string(),
                                          model.status().message()));
    }
    auto [it, inserted] = seen.emplace((*model)->name, dir);
    if (!inserted) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "object model name \"%s\" is served twice: by %s and by %s; model names must be "
          "unique",
          (*model)->name, it->second.string(), dir.string()));
    }
    models.push_back(*std::move(model));
  }
  return FromModels(std::move(models));
}

absl::StatusOr<std::unique_ptr<ModelRegistry>> ModelRegistry::FromModels(
    std::vector<std::shared_ptr<const aor::ObjectModel>> models) {
  absl::flat_hash_map<std::string, int> seen;
  for (const auto& m : models) {
    if (!seen.emplace(m->name, 1).second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("object model name \"%s\" appears twice; names must be unique", m->name));
    }
  }
  auto registry = std::unique_ptr<ModelRegistry>(new ModelRegistry());
  registry->models_ = std::move(models);
  return registry;
}

absl::StatusOr<std::shared_ptr<const aor::ObjectModel>> ModelRegistry::Find(
    std::string_view name) const {
  // A handful of models: a linear scan beats hashing.
  for (const auto& m : models_) {
    if (m->name == name) return m;
  }
  std::string shown(name.substr(0, 64));
  return absl::NotFoundError(
      absl::StrFormat("no object model \"%s\"; available models: %s", shown, NameList()));
}

std::string ModelRegistry::NameList() const {
  if (models_.empty()) return "none";
  return absl::StrJoin(models_, ", ",
                       [](std::string* out, const auto& m) { out->append(m->name); });
}

}  // namespace rubi::server
