// ModelRegistry: the object models rubid serves, loaded once at startup and
// immutable afterwards (safe to read from any thread without locking).
// Model names must be unique; a duplicate is a startup error naming both
// directories. A directory that also holds an image classifier
// (observation_classifier.json, written by rubi-train) gets an
// ObservationModelRuntime, so Observe can take images for that model; its
// labels must equal the model's, in order (a startup error otherwise). Other
// models stay belief-only.
#ifndef RUBI_SERVER_MODEL_REGISTRY_H_
#define RUBI_SERVER_MODEL_REGISTRY_H_

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "models/aor/object_model.h"
#include "models/aor_learn/observation.h"

namespace rubi::server {

class ModelRegistry {
 public:
  // The subfolders of `parent` holding a manifest.json (object model
  // directories), sorted by name; none when `parent` does not exist.
  static std::vector<std::filesystem::path> ModelDirsUnder(const std::filesystem::path& parent);
  // Loads every directory with LoadObjectModel, in order. No directories is
  // valid: rubid then serves faces and analytics, and ActiveRecognition
  // answers FAILED_PRECONDITION saying how to add a model.
  static absl::StatusOr<std::unique_ptr<ModelRegistry>> Load(
      const std::vector<std::filesystem::path>& dirs);
  // For tests and embedders that build models in memory.
  // `image_models` (optional) holds each model's image classifier by index
  // (nullptr: belief-only); its size must match `models` when not empty.
  static absl::StatusOr<std::unique_ptr<ModelRegistry>> FromModels(
      std::vector<std::shared_ptr<const aor::ObjectModel>> models,
      std::vector<std::shared_ptr<const aor::learn::ObservationModelRuntime>> image_models = {});

  // NOT_FOUND listing the available models when `name` is unknown.
  absl::StatusOr<std::shared_ptr<const aor::ObjectModel>> Find(std::string_view name) const;
  const std::vector<std::shared_ptr<const aor::ObjectModel>>& models() const { return models_; }
  // The image classifier of the model called `name`; nullptr when the model
  // is unknown or belief-only.
  const aor::learn::ObservationModelRuntime* ImageModel(std::string_view name) const;
  // "a, b, c" (or "none").
  std::string NameList() const;
  // FAILED_PRECONDITION saying how to add a model (no model is loaded).
  static absl::Status NoModels();

 private:
  ModelRegistry() = default;
  std::vector<std::shared_ptr<const aor::ObjectModel>> models_;
  std::vector<std::shared_ptr<const aor::learn::ObservationModelRuntime>> image_models_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_MODEL_REGISTRY_H_
