#pragma once
//! \file model_file.hpp
//! The versioned elmcal model file (JSON): an ELM with its scaler, weights,
//! activation, input/output spec, training metadata and, when the model
//! belongs to a robot, the robot's name and URDF digest. Written atomically
//! (temporary file + rename); readable from C++ without Python.

#include <elmcal/elm/elm.hpp>

#include <string>
#include <vector>

namespace elmcal {

//! The format version this build writes and reads.
constexpr int kModelFormatVersion = 1;

//! Everything in a model file besides the network parameters.
struct ModelMeta {
  std::vector<std::string> inputs;   //!< input names with units, e.g. "x_m"
  std::vector<std::string> outputs;  //!< output names with units, e.g. "dx_mm"
  long n_train = 0;                  //!< training samples
  std::vector<double> train_rmse;    //!< per output, in the output units
  double train_time_s = 0;
  std::string created;               //!< ISO 8601 UTC time of writing (set by save_model if empty)
  std::string robot_name;            //!< empty when the model belongs to no robot
  std::string robot_urdf_digest;     //!< RobotModel::urdf_digest() of that robot
  std::string extra_json = "{}";     //!< a JSON object stored verbatim under "extra" (e.g. domain of validity)
};

//! Write atomically; on any failure the target file is left as it was.
//! \throws Error naming the path.
void save_model(const std::string& path, const Elm& elm, ModelMeta meta);

//! Read a model file. \throws Error naming the path and the problem: not JSON
//! (with the byte offset), truncated, unknown format or version, a missing or
//! malformed field, inconsistent sizes.
Elm load_model(const std::string& path, ModelMeta* meta = nullptr);

//! The same from/to text (the file content).
std::string model_to_json(const Elm& elm, const ModelMeta& meta);
Elm model_from_json(const std::string& text, ModelMeta* meta = nullptr, const std::string& source = "<string>");

}  // namespace elmcal
