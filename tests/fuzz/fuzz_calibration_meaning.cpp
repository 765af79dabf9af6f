// Fuzz target: what a calibration file *means*. A valid calibration (kinematic parameters, joint
// series, a learned residual with its domain, registration, cell) is made once; the input bytes
// then drive structured edits of it -- a number replaced by a hostile one (1e300, -1e300, 0,
// 1e-300, a huge integer), an array truncated or swapped for a scalar, an object for a string, a
// null, deep nesting -- and the edited file is loaded, predicted on joints drawn from the input
// and compensated. Every outcome must be a named elmcal::Error or finite, bounded answers
// (a prediction within 100 m of the base, a command within max_correction of its target).
#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/calibration/calibration.hpp>
#include <elmcal/compensation/compensator.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/kinematics/robot_model.hpp>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

namespace {

using json = nlohmann::json;

// Reads the fuzzer's bytes as a stream of small integers (zeros once they run out).
struct Bytes {
  const std::uint8_t* d;
  std::size_t n, i = 0;
  unsigned u8() { return i < n ? d[i++] : 0u; }
  unsigned u16() { return u8() | (u8() << 8); }
};

// A calibration with every part: NS 12-1.85 seen by a twin with geometric, joint and gravity
// errors, fitted as joint harmonics + learned residual (made once).
const json& base_file() {
  static const json base = [] {
    using namespace elmcal;
    const RobotModel nominal = RobotModel::preset("ns12-185");
    GeometricPerturbation g = GeometricPerturbation::thesis();
    g.joints["joint2"].zero_offset = 2e-4;
    const RobotModel real = nominal.perturbed(g);
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    const int n = 120;
    MatrixX Q(n, 6), P(n, 3);
    const VectorX lo = nominal.lower_limits(), hi = nominal.upper_limits();
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < 6; ++j) {
        const double span = std::min(hi[j] - lo[j], 3.0);
        Q(i, j) = 0.5 * (lo[j] + hi[j]) + 0.4 * span * u(rng);
      }
      const VectorX q = Q.row(i).transpose();
      P.row(i) = (real.fk(q).translation() + Vector3(0.0, 0.0, 0.0)).transpose();
      P(i, 0) += 3e-4 * std::sin(3.0 * q[0]);  // a joint-1 gear harmonic for the series
    }
    CalibrateOptions o;
    o.folds = 3;
    const auto cal = fit_candidate(nominal, Q, P, "joint_harmonics+learned", o);
    return json::parse(cal->to_json());
  }();
  return base;
}

// A key as a JSON pointer token ("~" -> "~0", "/" -> "~1").
std::string escape(const std::string& key) {
  std::string out;
  for (char c : key) out += c == '~' ? std::string("~0") : c == '/' ? std::string("~1") : std::string(1, c);
  return out;
}

// Every path (JSON pointer) to a leaf or container of the file.
void paths(const json& j, const std::string& at, std::vector<std::string>& out) {
  out.push_back(at);
  if (j.is_object())
    for (auto it = j.begin(); it != j.end(); ++it) paths(it.value(), at + "/" + escape(it.key()), out);
  else if (j.is_array() && j.size() <= 64)
    for (std::size_t k = 0; k < j.size(); ++k) paths(j[k], at + "/" + std::to_string(k), out);
}

json hostile(unsigned pick, const json& was) {
  static const double numbers[] = {1e300, -1e300, 0.0, -0.0, 1e-300, 1e15, -1.0, 0.5, 7.0, 3.5e9, 1e-9, 2.0 * M_PI};
  switch (pick % 10) {
    case 0:
    case 1:
    case 2: return numbers[(pick / 10) % (sizeof numbers / sizeof numbers[0])];
    case 3: return nullptr;
    case 4: return "x";
    case 5: return json::array();
    case 6: return json::object();
    case 7: {  // nesting
      json deep = 1.0;
      for (unsigned k = 0; k < 70 + pick % 40; ++k) deep = json::array({deep});
      return deep;
    }
    case 8: {  // an array of another length
      if (!was.is_array() || was.empty()) return json::array({1.0, 2.0});
      json a = was;
      if (pick & 0x100) a.erase(a.size() - 1);
      else a.push_back(a.back());
      return a;
    }
    default: return (pick & 1) ? json(static_cast<std::int64_t>(1) << 62) : json(true);
  }
}

// A finding: what was edited and what went wrong, then abort (the driver keeps the input).
[[noreturn]] void finding(const std::vector<std::string>& edits, const std::string& what) {
  std::fprintf(stderr, "fuzz_calibration_meaning: %s after editing", what.c_str());
  for (const auto& e : edits) std::fprintf(stderr, " %s", e.c_str());
  std::fprintf(stderr, "\n");
  std::abort();
}

}  // namespace

// The base calibration is fitted before the first input (seconds under the sanitizers: not an
// input's time, which libFuzzer's -timeout bounds).
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  base_file();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace elmcal;
  Bytes in{data, size};
  json file = base_file();
  std::vector<std::string> where;
  paths(file, "", where);
  const unsigned n_edits = 1 + in.u8() % 4;
  std::vector<std::string> edits;
  for (unsigned e = 0; e < n_edits; ++e) {
    const std::string& p = where[in.u16() % where.size()];
    if (p.empty()) continue;  // not the whole file
    const json::json_pointer ptr(p);
    if (!file.contains(ptr)) continue;  // an earlier edit removed it
    file[ptr] = hostile(in.u16() | (in.u8() << 16), file[ptr]);
    edits.push_back(p + "=" + file[ptr].dump().substr(0, 40));
  }
  std::shared_ptr<const Calibration> cal;
  try {
    cal = Calibration::from_json(file.dump(), "fuzz");
  } catch (const Error&) {
    return 0;  // refused, named
  }
  const int dof = cal->dof();
  if (cal->robot_free()) {  // an error model without a robot (an edit can make one): errors, not points
    for (int cols : {3, dof}) {
      try {
        MatrixX X(4, cols);
        for (Eigen::Index r = 0; r < X.rows(); ++r)
          for (Eigen::Index c = 0; c < X.cols(); ++c) X(r, c) = -2000.0 + 4000.0 * (in.u8() / 255.0);
        const MatrixX E = cal->predict_error(X);
        if (!E.allFinite() || (E.size() && E.cwiseAbs().maxCoeff() > 100.0)) finding(edits, "a robot-free error beyond 100 m");
      } catch (const Error&) {
      }
    }
    return 0;
  }
  std::vector<double> q(static_cast<std::size_t>(dof));
  const VectorX lo = cal->nominal().lower_limits(), hi = cal->nominal().upper_limits();
  for (int k = 0; k < 4; ++k) {
    for (int j = 0; j < dof; ++j) {
      const double span = std::isfinite(hi[j] - lo[j]) ? std::min(hi[j] - lo[j], 12.0) : 6.0;
      q[static_cast<std::size_t>(j)] = (std::isfinite(lo[j]) ? lo[j] : -3.0) + span * (in.u8() / 255.0);
    }
    for (auto policy : {DomainPolicy::Skip, DomainPolicy::Clamp}) {
      const Vector3 p = cal->predict_base(q.data(), policy);
      if (!p.allFinite() || p.norm() > 100.0) finding(edits, "a prediction of " + std::to_string(p.norm()) + " m");
    }
  }
  try {
    CompensatorOptions co;
    const Compensator comp(cal, co);
    CompensatorInput ci;
    ci.T_frame_target.translation() = Vector3(1.0 + 0.2 * (in.u8() / 255.0), 0.1, 1.0);
    ci.T_frame_target.linear() = (Eigen::AngleAxisd(M_PI / 2, Vector3::UnitY())).toRotationMatrix();
    CompensatorOutput out;
    const CompStatus s = comp.update(ci, out);
    if (executable(s)) {
      if (!out.q_command.allFinite() || !out.T_frame_command.matrix().allFinite()) finding(edits, "a non-finite command");
      if ((out.T_frame_command.translation() - ci.T_frame_target.translation()).norm() > co.max_correction_m + 1e-9)
        finding(edits, "a command beyond max_correction");
    }
  } catch (const Error&) {
  }
  return 0;
}
