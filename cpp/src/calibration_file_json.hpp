#pragma once
// Internal to the calibration file (elmcal-calibration, JSON), between its rooms: the writer
// (calibration_file_write.cpp), the reader by section (calibration_file_read.cpp) and the checks of
// what a file says (calibration_file_check.cpp). Not installed.
#include "json_read.hpp"

#include <elmcal/calibration/calibration.hpp>
#include <elmcal/core/error.hpp>

#include <nlohmann/json.hpp>

#include <cmath>
#include <string>

namespace elmcal::detail {

using json = nlohmann::json;

constexpr const char* kCalibrationFormat = "elmcal-calibration";

// The counts a file may hold, so that a compensation's time per target is bounded for any file the
// reader accepts (the nearest reference and the domain's nearest sample are searched per target
// without a seed; a series' coverage per evaluation): calibrate writes at most 500 references.
constexpr std::size_t kMaxReferences = 500;
constexpr std::size_t kMaxOtherPoints = 63;  // a rigid body's other measured points
constexpr std::size_t kMaxCoverageIntervals = 4096;  // per joint
constexpr Eigen::Index kMaxDomainSamples = 20000;
//! Angles a file may give in degrees (the measurement CSV's bound).
constexpr double kMaxAbsDeg = 1e5;

// Reads fields with errors that name the file and the field.
struct Reader {
  std::string src;
  [[noreturn]] void fail(const std::string& path, const std::string& what) const {
    throw InputError("calibration file " + src + ": " + (path.empty() ? "" : "field '" + path + "': ") + what);
  }
  const json& at(const json& j, const std::string& key, const std::string& path) const {
    if (!j.is_object()) fail(path, "expected an object");
    auto it = j.find(key);
    if (it == j.end()) fail(path.empty() ? key : path + "." + key, "missing");
    return *it;
  }
  double num(const json& j, const std::string& path) const {
    if (!j.is_number()) fail(path, "expected a number, got " + std::string(j.type_name()));
    const double v = j.get<double>();
    if (!std::isfinite(v)) fail(path, "not finite");
    return v;
  }
  std::string str(const json& j, const std::string& path) const {
    if (!j.is_string()) fail(path, "expected a string, got " + std::string(j.type_name()));
    return j.get<std::string>();
  }
  bool boolean(const json& j, const std::string& path) const {
    if (!j.is_boolean()) fail(path, "expected true or false");
    return j.get<bool>();
  }
  int integer(const json& j, const std::string& path, int lo, int hi) const {
    const double v = num(j, path);
    if (v != std::floor(v) || v < lo || v > hi)
      fail(path, "expected a whole number in " + std::to_string(lo) + ".." + std::to_string(hi));
    return static_cast<int>(v);
  }
  VectorX vec(const json& j, const std::string& path, Eigen::Index n = -1) const {
    if (!j.is_array()) fail(path, "expected an array");
    if (n >= 0 && static_cast<Eigen::Index>(j.size()) != n)
      fail(path, "expected " + std::to_string(n) + " values, got " + std::to_string(j.size()));
    VectorX v(static_cast<Eigen::Index>(j.size()));
    for (std::size_t i = 0; i < j.size(); ++i) v[static_cast<Eigen::Index>(i)] = num(j[i], path + "[" + std::to_string(i) + "]");
    return v;
  }
  Transform transform(const json& j, const std::string& path) const {
    if (!j.is_array() || j.size() != 4) fail(path, "expected a 4 x 4 matrix");
    Eigen::Matrix4d M;
    for (int r = 0; r < 4; ++r) M.row(r) = vec(j[static_cast<std::size_t>(r)], path, 4).transpose();
    const Matrix3 R = M.topLeftCorner<3, 3>();
    if ((R.transpose() * R - Matrix3::Identity()).norm() > 1e-6 || R.determinant() < 0 ||
        (M.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-12)
      fail(path, "not a rigid transform (rotation part not orthonormal, or last row not 0 0 0 1)");
    Transform T = Transform::Identity();
    T.linear() = R;
    T.translation() = M.topRightCorner<3, 1>();
    return T;
  }
  Domain domain(const json& j, const std::string& path, Eigen::Index n) const {
    Domain d;
    d.lower = vec(at(j, "lower", path), path + ".lower", n);
    d.upper = vec(at(j, "upper", path), path + ".upper", n);
    const json& s = at(j, "samples", path);
    if (!s.is_array()) fail(path + ".samples", "expected an array of rows");
    if (static_cast<Eigen::Index>(s.size()) > kMaxDomainSamples)
      fail(path + ".samples", std::to_string(s.size()) + " samples: at most " + std::to_string(kMaxDomainSamples) +
                                  " (the domain is searched per target)");
    d.samples.resize(static_cast<Eigen::Index>(s.size()), n);
    for (std::size_t i = 0; i < s.size(); ++i)
      d.samples.row(static_cast<Eigen::Index>(i)) = vec(s[i], path + ".samples[" + std::to_string(i) + "]", n).transpose();
    d.max_distance = num(at(j, "max_distance", path), path + ".max_distance");
    if (d.max_distance < 0) fail(path + ".max_distance", "must be >= 0");
    return d;
  }
};

// The checks of a file's content once read (calibration_file_check.cpp).
void check_report(const Reader& r, const json& rep);
void check_plausible(const Reader& r, const Calibration::Parts& p);
void check_predictions(const Reader& r, const Calibration& cal);

}  // namespace elmcal::detail
