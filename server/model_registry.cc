#include "server/model_registry.h"

#include <algorithm>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace rubi::server {
namespace {
constexpr char kClassifierFile[] = "observation_classifier.json";
}  // namespace

std::vector<std::filesystem::path> ModelRegistry::ModelDirsUnder(
    const std::filesystem::path& parent) {
  std::vector<std::filesystem::path> out;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(parent, ec)) {
    if (entry.is_directory(ec) && std::filesystem::exists(entry.path() / "manifest.json", ec)) {
      out.push_back(entry.path());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

absl::StatusOr<std::unique_ptr<ModelRegistry>> ModelRegistry::Load(
    const std::vector<std::filesystem::path>& dirs) {
  std::vector<std::shared_ptr<const aor::ObjectModel>> models;
  std::vector<std::shared_ptr<const aor::learn::ObservationModelRuntime>> image_models;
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
    std::error_code ec;
    if (!std::filesystem::exists(dir / kClassifierFile, ec)) {
      image_models.push_back(nullptr);  // belief-only model
      models.push_back(*std::move(model));
      continue;
    }
    // A classifier file that is there but unreadable is a startup error: a
    // silently belief-only model would fail every image Observe later.
    auto runtime = aor::learn::ObservationModelRuntime::Create(dir);
    if (!runtime.ok()) {
      return absl::Status(runtime.status().code(),
                          absl::StrFormat("loading the image classifier of %s: %s", dir.string(),
                                          runtime.status().message()));
    }
    if ((*runtime)->classifier().labels != (*model)->labels) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "object model directory %s: %s labels [%s] differ from the model's labels [%s]; "
          "retrain or rewrite one of them",
          dir.string(), kClassifierFile, absl::StrJoin((*runtime)->classifier().labels, ", "),
          absl::StrJoin((*model)->labels, ", ")));
    }
    image_models.push_back(*std::move(runtime));
    models.push_back(*std::move(model));
  }
  return FromModels(std::move(models), std::move(image_models));
}

absl::StatusOr<std::unique_ptr<ModelRegistry>> ModelRegistry::FromModels(
    std::vector<std::shared_ptr<const aor::ObjectModel>> models,
    std::vector<std::shared_ptr<const aor::learn::ObservationModelRuntime>> image_models) {
  if (image_models.empty()) image_models.resize(models.size());
  if (image_models.size() != models.size()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%d image classifiers for %d models; pass one (or nullptr) per model",
                        image_models.size(), models.size()));
  }
  absl::flat_hash_map<std::string, int> seen;
  for (const auto& m : models) {
    if (!seen.emplace(m->name, 1).second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("object model name \"%s\" appears twice; names must be unique", m->name));
    }
  }
  auto registry = std::unique_ptr<ModelRegistry>(new ModelRegistry());
  registry->models_ = std::move(models);
  registry->image_models_ = std::move(image_models);
  return registry;
}

const aor::learn::ObservationModelRuntime* ModelRegistry::ImageModel(std::string_view name) const {
  for (size_t i = 0; i < models_.size(); ++i) {
    if (models_[i]->name == name) return image_models_[i].get();
  }
  return nullptr;
}

absl::StatusOr<std::shared_ptr<const aor::ObjectModel>> ModelRegistry::Find(
    std::string_view name) const {
  // A handful of models: a linear scan beats hashing.
  for (const auto& m : models_) {
    if (m->name == name) return m;
  }
  if (models_.empty()) return NoModels();
  std::string shown(name.substr(0, 64));
  return absl::NotFoundError(
      absl::StrFormat("no object model \"%s\"; available models: %s", shown, NameList()));
}

absl::Status ModelRegistry::NoModels() {
  return absl::FailedPreconditionError(
      "no object models are loaded, so active recognition is off: train one (rubi-train all "
      "--coil DIR --out DIR, docs/aor-learning.md) and start rubid with --model-dir DIR, or put "
      "the model directory under var/models/aor (models_dir)");
}

std::string ModelRegistry::NameList() const {
  if (models_.empty()) return "none";
  return absl::StrJoin(models_, ", ",
                       [](std::string* out, const auto& m) { out->append(m->name); });
}

}  // namespace rubi::server
