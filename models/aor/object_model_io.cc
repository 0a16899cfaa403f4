// LoadObjectModel / SaveObjectModel: the manifest.json + *.npy directory
// format of docs/object-model-format.md. nlohmann-json is used without
// exceptions where possible (type checks before every access); the parse
// itself throws, and that is caught here and turned into a Status.
#include <unistd.h>

#include <atomic>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "models/aor/object_model.h"
#include "models/common/npy.h"
#include "nlohmann/json.hpp"

namespace rubi::aor {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr char kFormat[] = "rubi.object_model";
constexpr int kFormatVersion = 1;

// Sticky-error reader: after the first failure every accessor returns a
// default and the first message is kept, so parsing code reads straight.
class ManifestReader {
 public:
  explicit ManifestReader(fs::path dir) : dir_(std::move(dir)) {}
  bool ok() const { return status_.ok(); }
  const absl::Status& status() const { return status_; }
  void Fail(const std::string& key, const std::string& what) {
    if (ok()) {
      status_ = absl::InvalidArgumentError(
          absl::StrCat((dir_ / "manifest.json").string(), ": key '", key, "' ", what));
    }
  }

  // nullptr when absent (an error when required) or when an error occurred.
  const json* Child(const json& obj, const std::string& key, const std::string& path,
                    json::value_t type, bool required) {
    if (!ok()) return nullptr;
    const std::string full = path.empty() ? key : absl::StrCat(path, ".", key);
    auto it = obj.find(key);
    if (it == obj.end()) {
      if (required) Fail(full, "is missing");
      return nullptr;
    }
    const bool number_ok = type == json::value_t::number_float && it->is_number();
    const bool int_ok = type == json::value_t::number_integer && it->is_number_integer();
    if (it->type() != type && !number_ok && !int_ok) {
      Fail(full, absl::StrCat("must be ", json(type).type_name(), ", is ", it->type_name()));
      return nullptr;
    }
    return &*it;
  }
  std::string String(const json& obj, const std::string& key, const std::string& path,
                     bool required, std::string fallback = "") {
    const json* j = Child(obj, key, path, json::value_t::string, required);
    return j ? j->get<std::string>() : fallback;
  }
  double Number(const json& obj, const std::string& key, const std::string& path, bool required,
                double fallback = 0.0) {
    const json* j = Child(obj, key, path, json::value_t::number_float, required);
    return j ? j->get<double>() : fallback;
  }
  int64_t Int(const json& obj, const std::string& key, const std::string& path, bool required,
              int64_t fallback = 0) {
    const json* j = Child(obj, key, path, json::value_t::number_integer, required);
    return j ? j->get<int64_t>() : fallback;
  }
  // Reads the .npy file named by obj[key] and checks its rank.
  NpyArray Array(const json& obj, const std::string& key, const std::string& path, size_t rank) {
    const std::string full = path.empty() ? key : absl::StrCat(path, ".", key);
    const std::string file = String(obj, key, path, true);
    if (!ok()) return {};
    if (file.empty() || file.find('/') != std::string::npos || file == "." || file == "..") {
      Fail(full, absl::StrCat("= '", file, "' must be a file name inside the model directory"));
      return {};
    }
    absl::StatusOr<NpyArray> array = ReadNpy(dir_ / file);
    if (!array.ok()) {
      status_ = absl::Status(array.status().code(),
                             absl::StrCat("manifest key '", full, "': ", array.status().message()));
      return {};
    }
    if (array->shape.size() != rank) {
      Fail(full,
           absl::StrCat("-> ", file, " has ", array->shape.size(), " dimensions, expected ", rank));
      return {};
    }
    return *std::move(array);
  }

 private:
  fs::path dir_;
  absl::Status status_;
};

Eigen::MatrixXf ToMatrix(const NpyArray& a) {
  if (a.shape.size() != 2) return {};  // the reader already recorded why
  Eigen::MatrixXf m(a.shape[0], a.shape[1]);
  for (int64_t r = 0; r < a.shape[0]; ++r) {
    for (int64_t c = 0; c < a.shape[1]; ++c)
      m(r, c) = static_cast<float>(a.data[r * a.shape[1] + c]);
  }
  return m;
}

Eigen::VectorXf ToVector(const NpyArray& a) {
  if (a.shape.size() != 1) return {};
  Eigen::VectorXf v(a.shape[0]);
  for (int64_t i = 0; i < a.shape[0]; ++i) v(i) = static_cast<float>(a.data[i]);
  return v;
}

bool ParseActivation(const std::string& s, Activation* out) {
  if (s == "linear")
    *out = Activation::kLinear;
  else if (s == "relu")
    *out = Activation::kRelu;
  else if (s == "softmax")
    *out = Activation::kSoftmax;
  else
    return false;
  return true;
}

const char* ActivationName(Activation a) {
  switch (a) {
    case Activation::kRelu:
      return "relu";
    case Activation::kSoftmax:
      return "softmax";
    default:
      return "linear";
  }
}

DenseLayer ReadDense(ManifestReader& r, const json& j, const std::string& path,
                     const char* default_activation) {
  DenseLayer layer;
  NpyArray w = r.Array(j, "weight", path, 2);
  NpyArray b = r.Array(j, "bias", path, 1);
  const std::string act = r.String(j, "activation", path, false, default_activation);
  if (!r.ok()) return layer;
  if (!ParseActivation(act, &layer.activation)) {
    r.Fail(path + ".activation", absl::StrCat("= '", act, "' must be linear, relu or softmax"));
  }
  layer.weight = ToMatrix(w);
  layer.bias = ToVector(b);
  return layer;
}

PolicyInput ReadInput(ManifestReader& r, const json& j, const std::string& path) {
  const std::string in = r.String(j, "input", path, false, "posterior");
  if (in == "dirichlet_state") return PolicyInput::kDirichletState;
  if (in == "posterior_context") return PolicyInput::kPosteriorContext;
  if (in == "ranked_context") return PolicyInput::kRankedContext;
  if (in != "posterior" && r.ok()) {
    r.Fail(path + ".input",
           absl::StrCat("= '", in,
                        "' must be posterior, posterior_context, ranked_context or "
                        "dirichlet_state"));
  }
  return PolicyInput::kPosterior;
}

void ReadPolicy(ManifestReader& r, const json& j, const std::string& path, LearnedPolicy* out) {
  const std::string kind = r.String(j, "kind", path, true);
  out->description = r.String(j, "description", path, false);
  if (!r.ok()) return;
  if (kind == "qnetwork") {
    auto net = std::make_shared<QNetworkWeights>();
    net->input = ReadInput(r, j, path);
    const json* layers = r.Child(j, "layers", path, json::value_t::array, true);
    for (size_t i = 0; layers && i < layers->size() && r.ok(); ++i) {
      net->layers.push_back(
          ReadDense(r, (*layers)[i], absl::StrCat(path, ".layers[", i, "]"), "linear"));
    }
    out->kind = LearnedPolicy::Kind::kQNetwork;
    out->qnet = std::move(net);
  } else if (kind == "lstm") {
    auto net = std::make_shared<LstmWeights>();
    net->input = ReadInput(r, j, path);
    net->hidden = static_cast<int>(r.Int(j, "hidden", path, true));
    const json* layers = r.Child(j, "layers", path, json::value_t::array, true);
    for (size_t i = 0; layers && i < layers->size() && r.ok(); ++i) {
      const std::string lp = absl::StrCat(path, ".layers[", i, "]");
      LstmWeights::Layer layer;
      layer.w_ih = ToMatrix(r.Array((*layers)[i], "w_ih", lp, 2));
      if (r.ok()) layer.w_hh = ToMatrix(r.Array((*layers)[i], "w_hh", lp, 2));
      if (r.ok()) layer.bias = ToVector(r.Array((*layers)[i], "bias", lp, 1));
      net->layers.push_back(std::move(layer));
    }
    const json* readout = r.Child(j, "readout", path, json::value_t::object, true);
    if (readout) net->readout = ReadDense(r, *readout, path + ".readout", "softmax");
    out->kind = LearnedPolicy::Kind::kLstm;
    out->lstm = std::move(net);
  } else {
    r.Fail(path + ".kind", absl::StrCat("= '", kind, "' must be qnetwork or lstm"));
  }
}

absl::Status ParseManifest(ManifestReader& r, const json& root, const fs::path& dir,
                           ObjectModel* m) {
  if (!root.is_object()) {
    r.Fail("(root)", "must be a JSON object");
    return r.status();
  }
  const std::string format = r.String(root, "format", "", true);
  if (r.ok() && format != kFormat) {
    r.Fail("format", absl::StrCat("= '", format, "', expected '", kFormat, "'"));
  }
  const int64_t version = r.Int(root, "format_version", "", true);
  if (r.ok() && version != kFormatVersion) {
    r.Fail("format_version",
           absl::StrCat("= ", version, "; this build reads version ", kFormatVersion));
  }
  m->name = r.String(root, "name", "", false, dir.filename().string());
  if (m->name.empty()) m->name = dir.filename().string();
  m->description = r.String(root, "description", "", false);
  m->provenance = r.String(root, "provenance", "", false);
  if (const json* labels = r.Child(root, "labels", "", json::value_t::array, true)) {
    for (size_t i = 0; i < labels->size(); ++i) {
      if (!(*labels)[i].is_string()) {
        r.Fail(absl::StrCat("labels[", i, "]"), "must be a string");
        break;
      }
      m->labels.push_back((*labels)[i].get<std::string>());
    }
  }
  if (const json* actions = r.Child(root, "actions", "", json::value_t::object, true)) {
    const std::string kind = r.String(*actions, "kind", "actions", true);
    if (kind == "absolute")
      m->actions.kind = ActionKind::kAbsolute;
    else if (kind != "relative" && r.ok())
      r.Fail("actions.kind", absl::StrCat("= '", kind, "' must be relative or absolute"));
    if (const json* values = r.Child(*actions, "values", "actions", json::value_t::array, true)) {
      for (size_t i = 0; i < values->size(); ++i) {
        if (!(*values)[i].is_number()) {
          r.Fail(absl::StrCat("actions.values[", i, "]"), "must be a number");
          break;
        }
        m->actions.values.push_back((*values)[i].get<double>());
      }
    }
  }
  m->angle_tolerance = r.Number(root, "angle_tolerance", "", false, m->angle_tolerance);
  const int C = m->num_labels();
  if (const json* arms = r.Child(root, "arms", "", json::value_t::object, true)) {
    for (int a = 0; a < kNumArms && r.ok(); ++a) {
      const std::string an = ArmName(static_cast<Arm>(a));
      const std::string path = "arms." + an;
      const json* arm = r.Child(*arms, an, "arms", json::value_t::object, true);
      if (!arm) break;
      m->arm_range[a].min_angle = r.Number(*arm, "min_angle", path, true);
      m->arm_range[a].max_angle = r.Number(*arm, "max_angle", path, true);
      if (r.ok() && arm->contains("observation_model")) {
        NpyArray obs = r.Array(*arm, "observation_model", path, 3);
        if (!r.ok()) break;
        if (obs.shape[1] != C || obs.shape[2] != C) {
          r.Fail(path + ".observation_model",
                 absl::StrCat("has shape [", obs.shape[0], ", ", obs.shape[1], ", ", obs.shape[2],
                              "], expected [bins, ", C, ", ", C, "] (C = number of labels)"));
          break;
        }
        ObservationModel ob;
        ob.num_bins = static_cast<int>(obs.shape[0]);
        ob.num_labels = C;
        ob.probs.assign(obs.data.begin(), obs.data.end());
        m->observation[a] = std::move(ob);
      }
    }
  }
  if (const json* d = r.Child(root, "dirichlet", "", json::value_t::object, false)) {
    NpyArray alpha = r.Array(*d, "alpha", "dirichlet", 3);
    if (r.ok()) {
      const int64_t slots = static_cast<int64_t>(m->actions.size()) + 1;
      if (alpha.shape[0] != slots || alpha.shape[1] != C || alpha.shape[2] != C) {
        r.Fail("dirichlet.alpha", absl::StrCat("has shape [", alpha.shape[0], ", ", alpha.shape[1],
                                               ", ", alpha.shape[2], "], expected [actions + 1 = ",
                                               slots, ", ", C, ", ", C, "]"));
      } else {
        DirichletParams p;
        p.num_slots = static_cast<int>(slots);
        p.num_labels = C;
        p.alpha = std::move(alpha.data);
        p.ComputeNormalisers();
        m->dirichlet = std::move(p);
      }
    }
  }
  if (const json* policies = r.Child(root, "policies", "", json::value_t::object, false)) {
    for (auto it = policies->begin(); it != policies->end() && r.ok(); ++it) {
      const std::string path = "policies." + it.key();
      if (!it->is_object()) {
        r.Fail(path, "must be an object");
        break;
      }
      ReadPolicy(r, *it, path, &m->learned_policies[it.key()]);
    }
  }
  m->default_policy = r.String(root, "default_policy", "", false, "random");
  return r.status();
}

// Appends a tensor file to the temporary directory and returns its name.
std::string PutArray(const fs::path& dir, const std::string& file, std::vector<int64_t> shape,
                     std::vector<double> data, NpyDtype dtype, absl::Status* status) {
  if (status->ok())
    *status = WriteNpy(dir / file, NpyArray{std::move(shape), std::move(data)}, dtype);
  return file;
}

std::vector<double> MatrixData(const Eigen::MatrixXf& m) {
  std::vector<double> out;
  out.reserve(m.size());
  for (int64_t r = 0; r < m.rows(); ++r) {
    for (int64_t c = 0; c < m.cols(); ++c) out.push_back(m(r, c));
  }
  return out;
}

json PutDense(const fs::path& dir, const std::string& prefix, const DenseLayer& layer,
              absl::Status* st) {
  json j;
  j["weight"] = PutArray(dir, prefix + "_weight.npy", {layer.weight.rows(), layer.weight.cols()},
                         MatrixData(layer.weight), NpyDtype::kFloat32, st);
  j["bias"] =
      PutArray(dir, prefix + "_bias.npy", {layer.bias.size()},
               std::vector<double>(layer.bias.data(), layer.bias.data() + layer.bias.size()),
               NpyDtype::kFloat32, st);
  j["activation"] = ActivationName(layer.activation);
  return j;
}

const char* InputName(PolicyInput in) {
  switch (in) {
    case PolicyInput::kPosterior:
      return "posterior";
    case PolicyInput::kPosteriorContext:
      return "posterior_context";
    case PolicyInput::kRankedContext:
      return "ranked_context";
    case PolicyInput::kDirichletState:
      break;
  }
  return "dirichlet_state";
}

absl::Status WriteModelFiles(const ObjectModel& model, const fs::path& dir,
                             const std::string& model_card) {
  absl::Status st;
  json root;
  root["format"] = kFormat;
  root["format_version"] = kFormatVersion;
  root["name"] = model.name;
  root["description"] = model.description;
  root["provenance"] = model.provenance;
  root["labels"] = model.labels;
  root["actions"] = {
      {"kind", model.actions.kind == ActionKind::kRelative ? "relative" : "absolute"},
      {"values", model.actions.values}};
  root["angle_tolerance"] = model.angle_tolerance;
  const int C = model.num_labels();
  for (int a = 0; a < kNumArms; ++a) {
    const std::string an = ArmName(static_cast<Arm>(a));
    json arm = {{"min_angle", model.arm_range[a].min_angle},
                {"max_angle", model.arm_range[a].max_angle}};
    if (const auto& ob = model.observation[a]) {
      arm["observation_model"] = PutArray(dir, "obs_" + an + ".npy", {ob->num_bins, C, C},
                                          std::vector<double>(ob->probs.begin(), ob->probs.end()),
                                          NpyDtype::kFloat32, &st);
    }
    root["arms"][an] = arm;
  }
  if (const auto& d = model.dirichlet) {
    root["dirichlet"]["alpha"] = PutArray(dir, "dirichlet_alpha.npy", {d->num_slots, C, C},
                                          d->alpha, NpyDtype::kFloat64, &st);
  }
  root["policies"] = json::object();
  for (const auto& [name, p] : model.learned_policies) {
    json j;
    j["description"] = p.description;
    const std::string prefix = "policy_" + name;
    if (p.kind == LearnedPolicy::Kind::kQNetwork) {
      j["kind"] = "qnetwork";
      j["input"] = InputName(p.qnet->input);
      j["layers"] = json::array();
      for (size_t i = 0; i < p.qnet->layers.size(); ++i) {
        j["layers"].push_back(
            PutDense(dir, absl::StrCat(prefix, "_layer", i), p.qnet->layers[i], &st));
      }
    } else {
      const LstmWeights& l = *p.lstm;
      j["kind"] = "lstm";
      j["input"] = InputName(l.input);
      j["hidden"] = l.hidden;
      j["layers"] = json::array();
      for (size_t i = 0; i < l.layers.size(); ++i) {
        const auto& layer = l.layers[i];
        const std::string lp = absl::StrCat(prefix, "_layer", i);
        json lj;
        lj["w_ih"] = PutArray(dir, lp + "_w_ih.npy", {layer.w_ih.rows(), layer.w_ih.cols()},
                              MatrixData(layer.w_ih), NpyDtype::kFloat32, &st);
        lj["w_hh"] = PutArray(dir, lp + "_w_hh.npy", {layer.w_hh.rows(), layer.w_hh.cols()},
                              MatrixData(layer.w_hh), NpyDtype::kFloat32, &st);
        lj["bias"] =
            PutArray(dir, lp + "_bias.npy", {layer.bias.size()},
                     std::vector<double>(layer.bias.data(), layer.bias.data() + layer.bias.size()),
                     NpyDtype::kFloat32, &st);
        j["layers"].push_back(lj);
      }
      j["readout"] = PutDense(dir, prefix + "_readout", l.readout, &st);
    }
    root["policies"][name] = j;
  }
  root["default_policy"] = model.default_policy;
  if (!st.ok()) return st;
  for (const auto& [file, text] :
       {std::pair<std::string, std::string>{"manifest.json", root.dump(2) + "\n"},
        {"MODEL_CARD.md", model_card}}) {
    std::ofstream out(dir / file, std::ios::binary | std::ios::trunc);
    out << text;
    out.close();
    if (!out)
      return absl::DataLossError(absl::StrCat("writing ", (dir / file).string(), " failed"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::shared_ptr<const ObjectModel>> LoadObjectModel(const fs::path& dir) {
  const fs::path manifest = dir / "manifest.json";
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return absl::NotFoundError(absl::StrCat("model directory ", dir.string(), " does not exist"));
  }
  std::ifstream in(manifest);
  if (!in) return absl::NotFoundError(absl::StrCat(manifest.string(), " does not exist"));
  std::stringstream text;
  text << in.rdbuf();
  json root = json::parse(text.str(), nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) {
    return absl::InvalidArgumentError(absl::StrCat(manifest.string(), " is not valid JSON"));
  }
  auto model = std::make_shared<ObjectModel>();
  ManifestReader reader(dir);
  try {
    absl::Status st = ParseManifest(reader, root, dir, model.get());
    if (!st.ok()) return st;
  } catch (const json::exception& e) {  // defensive: accessors check types first
    return absl::InvalidArgumentError(absl::StrCat(manifest.string(), ": ", e.what()));
  }
  absl::Status st = model->Validate();
  if (!st.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(dir.string(), ": ", st.message()));
  }
  return std::shared_ptr<const ObjectModel>(std::move(model));
}

absl::Status SaveObjectModel(const ObjectModel& model, const fs::path& dir,
                             const std::string& model_card) {
  absl::Status st = model.Validate();
  if (!st.ok()) return st;
  static std::atomic<int> counter{0};
  const fs::path target = fs::absolute(dir).lexically_normal();
  const fs::path parent = target.parent_path();
  const std::string unique = absl::StrCat(getpid(), ".", counter++);
  const fs::path tmp = parent / absl::StrCat(".", target.filename().string(), ".tmp.", unique);
  const fs::path old = parent / absl::StrCat(".", target.filename().string(), ".old.", unique);
  std::error_code ec;
  fs::create_directories(parent, ec);
  fs::remove_all(tmp, ec);
  if (!fs::create_directory(tmp, ec)) {
    return absl::PermissionDeniedError(
        absl::StrCat("cannot create ", tmp.string(), ": ", ec.message()));
  }
  st = WriteModelFiles(model, tmp, model_card);
  if (!st.ok()) {
    fs::remove_all(tmp, ec);
    return st;
  }
  // POSIX cannot swap two directories atomically: move the old one aside,
  // move the new one in, then delete the old one. A reader sees either the
  // complete old model, the complete new one, or (for an instant) none.
  const bool had_old = fs::exists(target, ec);
  if (had_old) {
    fs::rename(target, old, ec);
    if (ec) {
      fs::remove_all(tmp, ec);
      return absl::PermissionDeniedError(
          absl::StrCat("cannot move existing ", target.string(), " aside: ", ec.message()));
    }
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    const std::string msg = ec.message();
    if (had_old) fs::rename(old, target, ec);
    fs::remove_all(tmp, ec);
    return absl::PermissionDeniedError(
        absl::StrCat("cannot move new model into ", target.string(), ": ", msg));
  }
  if (had_old) fs::remove_all(old, ec);
  return absl::OkStatus();
}

}  // namespace rubi::aor
