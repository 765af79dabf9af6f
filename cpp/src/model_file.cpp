#include "atomic_file.hpp"
#include "json_read.hpp"

#include <elmcal/core/error.hpp>
#include <elmcal/elm/model_file.hpp>

#include <nlohmann/json.hpp>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <sstream>
#include <unistd.h>

namespace elmcal {

namespace {

using json = nlohmann::json;

json matrix_rows(const MatrixX& M) {
  json rows = json::array();
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    json r = json::array();
    for (Eigen::Index j = 0; j < M.cols(); ++j) r.push_back(M(i, j));
    rows.push_back(std::move(r));
  }
  return rows;
}

json vector_json(const Eigen::VectorXd& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

struct Reader {
  const std::string& src;
  [[noreturn]] void fail(const std::string& what) const { throw Error("model file " + src + ": " + what); }
  const json& field(const json& j, const char* name, const char* where = "") const {
    auto it = j.find(name);
    if (it == j.end()) fail(std::string("missing field '") + where + name + "'");
    return *it;
  }
  double number(const json& j, const std::string& what) const {
    if (!j.is_number()) fail("'" + what + "' must be a number");
    return j.get<double>();
  }
  Eigen::VectorXd vec(const json& j, const std::string& what) const {
    if (!j.is_array()) fail("'" + what + "' must be an array of numbers");
    Eigen::VectorXd v(static_cast<Eigen::Index>(j.size()));
    for (std::size_t i = 0; i < j.size(); ++i) v[static_cast<Eigen::Index>(i)] = number(j[i], what + "[" + std::to_string(i) + "]");
    return v;
  }
  MatrixX mat(const json& j, const std::string& what) const {
    if (!j.is_array() || j.empty()) fail("'" + what + "' must be a non-empty array of rows");
    const std::size_t cols = j[0].is_array() ? j[0].size() : 0;
    MatrixX M(static_cast<Eigen::Index>(j.size()), static_cast<Eigen::Index>(cols));
    for (std::size_t i = 0; i < j.size(); ++i) {
      if (!j[i].is_array() || j[i].size() != cols)
        fail("'" + what + "' row " + std::to_string(i) + " does not have " + std::to_string(cols) + " entries");
      for (std::size_t k = 0; k < cols; ++k)
        M(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(k)) = number(j[i][k], what);
    }
    return M;
  }
  std::string str(const json& j, const std::string& what) const {
    if (!j.is_string()) fail("'" + what + "' must be a string");
    return j.get<std::string>();
  }
};

}  // namespace

std::string model_to_json(const Elm& elm, const ModelMeta& meta) {
  if (!elm.is_fitted()) throw InputError("save_model: the ELM is not fitted");
  const ElmOptions& o = elm.options();
  json j;
  j["format"] = "elmcal-model";
  j["version"] = kModelFormatVersion;
  j["model"] = "elm";
  j["task"] = to_string(o.task);
  j["activation"] = to_string(o.activation);
  j["init"] = to_string(o.init);
  j["solver"] = to_string(o.solver);
  j["alpha"] = o.alpha;
  j["seed"] = o.seed;
  j["hidden"] = o.hidden;
  j["inputs"] = meta.inputs;
  j["outputs"] = meta.outputs;
  j["labels"] = elm.labels();
  j["scaler"] = {{"mean", vector_json(elm.input_mean())}, {"scale", vector_json(elm.input_scale())}};
  j["input_weights"] = matrix_rows(elm.input_weights());
  j["biases"] = vector_json(elm.biases());
  j["output_weights"] = matrix_rows(elm.output_weights());
  j["training"] = {{"n", meta.n_train}, {"rmse", meta.train_rmse}, {"train_time_s", meta.train_time_s},
                   {"created", meta.created.empty() ? detail::now_utc() : meta.created}};
  if (!meta.robot_name.empty() || !meta.robot_urdf_digest.empty())
    j["robot"] = {{"name", meta.robot_name}, {"urdf_digest", meta.robot_urdf_digest}};
  json extra;
  try {
    extra = json::parse(meta.extra_json.empty() ? "{}" : meta.extra_json);
  } catch (const json::parse_error& e) {
    throw InputError(std::string("save_model: extra metadata is not valid JSON: ") + e.what());
  }
  if (!extra.is_object()) throw InputError("save_model: extra metadata must be a JSON object");
  j["extra"] = extra;
  return j.dump(1);
}

namespace {
Elm model_from_json_impl(const std::string& text, ModelMeta* meta, const std::string& source);
}  // namespace

Elm model_from_json(const std::string& text, ModelMeta* meta, const std::string& source) {
  try {
    return model_from_json_impl(text, meta, source);
  } catch (const json::exception& e) {  // a field of the wrong type, a number beyond double, ...
    throw Error("model file " + source + ": malformed: " + e.what());
  }
}

namespace {
Elm model_from_json_impl(const std::string& text, ModelMeta* meta, const std::string& source) {
  Reader r{source};
  json j;
  try {
    j = detail::parse_json(text, "JSON");
  } catch (const InputError& e) {
    r.fail(e.what());
  }
  if (!j.is_object()) r.fail("not a JSON object");
  if (!j.contains("format") || j["format"] != "elmcal-model") r.fail("not an elmcal model file (no \"format\": \"elmcal-model\")");
  const json& ver = r.field(j, "version");
  if (!ver.is_number_integer()) r.fail("'version' must be an integer");
  if (ver.get<int>() != kModelFormatVersion)
    r.fail("format version " + std::to_string(ver.get<int>()) + " is not supported (this elmcal reads version " +
           std::to_string(kModelFormatVersion) + ")");
  if (r.str(r.field(j, "model"), "model") != "elm") r.fail("unknown model type '" + j["model"].get<std::string>() + "'");
  ElmOptions o;
  try {
    o.task = parse_task(r.str(r.field(j, "task"), "task"));
    o.activation = parse_activation(r.str(r.field(j, "activation"), "activation"));
    o.init = parse_init(r.str(r.field(j, "init"), "init"));
    o.solver = parse_solver(r.str(r.field(j, "solver"), "solver"));
  } catch (const InputError& e) {
    r.fail(e.what());
  }
  // "alpha" since 0.2; files written before name it "lambda".
  const char* alpha_key = j.contains("alpha") || !j.contains("lambda") ? "alpha" : "lambda";
  o.alpha = r.number(r.field(j, alpha_key), alpha_key);
  const json& hidden = r.field(j, "hidden");
  if (!hidden.is_number_integer() || hidden.get<long>() < 1) r.fail("'hidden' must be a positive integer");
  o.hidden = hidden.get<int>();
  if (j.contains("seed") && j["seed"].is_number_unsigned()) o.seed = j["seed"].get<std::uint64_t>();
  const json& scaler = r.field(j, "scaler");
  std::vector<long> labels;
  if (j.contains("labels")) {
    if (!j["labels"].is_array()) r.fail("'labels' must be an array");
    for (const auto& l : j["labels"]) {
      if (!l.is_number_integer()) r.fail("'labels' must hold integers");
      labels.push_back(l.get<long>());
    }
  }
  Elm elm;
  try {
    elm = Elm::from_parameters(o, r.mat(r.field(j, "input_weights"), "input_weights"), r.vec(r.field(j, "biases"), "biases"),
                               r.mat(r.field(j, "output_weights"), "output_weights"),
                               r.vec(r.field(scaler, "mean", "scaler."), "scaler.mean"),
                               r.vec(r.field(scaler, "scale", "scaler."), "scaler.scale"), labels);
  } catch (const InputError& e) {
    r.fail(e.what());
  }
  if (meta) {
    ModelMeta m;
    for (const auto& s : r.field(j, "inputs")) m.inputs.push_back(r.str(s, "inputs"));
    for (const auto& s : r.field(j, "outputs")) m.outputs.push_back(r.str(s, "outputs"));
    if (static_cast<int>(m.inputs.size()) != elm.n_inputs())
      r.fail("'inputs' names " + std::to_string(m.inputs.size()) + " inputs, the weights have " + std::to_string(elm.n_inputs()));
    if (static_cast<int>(m.outputs.size()) != elm.n_outputs())
      r.fail("'outputs' names " + std::to_string(m.outputs.size()) + " outputs, the weights have " + std::to_string(elm.n_outputs()));
    const json& t = r.field(j, "training");
    m.n_train = static_cast<long>(r.number(r.field(t, "n", "training."), "training.n"));
    for (const auto& v : r.field(t, "rmse", "training.")) m.train_rmse.push_back(r.number(v, "training.rmse"));
    m.train_time_s = r.number(r.field(t, "train_time_s", "training."), "training.train_time_s");
    m.created = r.str(r.field(t, "created", "training."), "training.created");
    if (j.contains("robot")) {
      m.robot_name = r.str(r.field(j["robot"], "name", "robot."), "robot.name");
      m.robot_urdf_digest = r.str(r.field(j["robot"], "urdf_digest", "robot."), "robot.urdf_digest");
    }
    m.extra_json = j.contains("extra") ? j["extra"].dump() : "{}";
    *meta = std::move(m);
  }
  return elm;
}
}  // namespace

void save_model(const std::string& path, const Elm& elm, ModelMeta meta) {
  if (meta.created.empty()) meta.created = detail::now_utc();
  detail::write_file_atomic(path, model_to_json(elm, meta), "model file");
}

Elm load_model(const std::string& path, ModelMeta* meta) {
  return model_from_json(detail::read_file(path, "model file"), meta, "'" + path + "'");
}

}  // namespace elmcal
