#include "targets.hpp"

#include <cstdio>

#include <elmcal/kinematics/comau.hpp>
#include <elmcal/core/error.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>

namespace elmcal::controller {

namespace {

// True when the line names x_mm, y_mm and z_mm: a header.
bool is_header(const std::string& line) {
  return line.find("x_mm") != std::string::npos && line.find("y_mm") != std::string::npos &&
         line.find("z_mm") != std::string::npos;
}

// True for "j<digits>_deg" or "j<digits>_mm": a joint column; `index` its number.
bool joint_column_name(const std::string& n, int& index) {
  const std::size_t u = n.rfind('_');
  if (n.size() < 4 || n[0] != 'j' || u == std::string::npos || u < 2) return false;
  const std::string unit = n.substr(u + 1), digits = n.substr(1, u - 1);
  if ((unit != "deg" && unit != "mm") || digits.size() > 3 ||
      !std::all_of(digits.begin(), digits.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
    return false;
  index = std::stoi(digits);
  return true;
}

// The joint columns j1.. of a header (each _deg, or _mm for a prismatic joint; checked against the
// robot's `expected` names when given), appended to `cols` with their factor to SI in `units`.
template <class Col>
void joint_columns(const std::vector<std::string>& names, const std::string& where, const std::vector<std::string>& expected,
                   const Col& col, std::vector<int>& cols, std::vector<double>& units) {
  units.clear();
  for (int k = 1; k <= kMaxJoints; ++k) {
    const std::string j = "j" + std::to_string(k);
    const int d = col(j + "_deg"), m = col(j + "_mm");
    if (d >= 0 && m >= 0) throw InputError(where + "the header names both " + j + "_deg and " + j + "_mm");
    if (d < 0 && m < 0) break;
    const std::string name = d >= 0 ? j + "_deg" : j + "_mm";
    if (static_cast<std::size_t>(k) <= expected.size() && expected[static_cast<std::size_t>(k - 1)] != name)
      throw InputError(where + "column '" + name + "': joint " + std::to_string(k) + " of the robot is " +
                       (d >= 0 ? "prismatic" : "a rotation") + ", its column is '" + expected[static_cast<std::size_t>(k - 1)] + "'");
    cols.push_back(d >= 0 ? d : m);
    units.push_back(d >= 0 ? M_PI / 180.0 : 1e-3);
  }
  for (const auto& n : names) {  // a joint column beyond the first gap: the joints must be j1..jn
    int k = 0;
    if (joint_column_name(n, k) && k > static_cast<int>(units.size()))
      throw InputError(where + "joint columns must be j1..jn (each _deg, or _mm for a prismatic joint) without gaps (n <= " +
                       std::to_string(kMaxJoints) + "), got '" + n + "'");
  }
}

// Column positions: x, y, z, e1, e2, e3 (-1: absent), then j1.. (as many as the header names, each
// _deg or _mm: `units` gets its factor to SI, checked against the robot's `expected` names when
// given); `pose_col` the pose column's (-1: none).
std::vector<int> header_columns(const std::string& line, int no, int& pose_col, const std::vector<std::string>& expected,
                                std::vector<double>& units) {
  std::vector<std::string> names;
  std::stringstream hs(line);
  std::string tok;
  while (std::getline(hs, tok, ',')) {
    const auto f = tok.find_first_not_of(" \t\r"), l = tok.find_last_not_of(" \t\r");
    names.push_back(f == std::string::npos ? "" : tok.substr(f, l - f + 1));
  }
  const std::string where = "targets line " + std::to_string(no) + ": ";
  for (std::size_t i = 0; i < names.size(); ++i)
    for (std::size_t k = i + 1; k < names.size(); ++k)
      if (!names[i].empty() && names[i] == names[k])
        throw InputError(where + "the header names column '" + names[i] + "' twice");
  auto col = [&](const std::string& n) {
    const auto it = std::find(names.begin(), names.end(), n);
    return it == names.end() ? -1 : static_cast<int>(it - names.begin());
  };
  pose_col = col("pose");
  std::vector<int> cols;
  const char* xyz[3] = {"x_mm", "y_mm", "z_mm"};
  const char* eul[3] = {"e1_deg", "e2_deg", "e3_deg"};
  for (int k = 0; k < 3; ++k) {
    cols.push_back(col(xyz[k]));
    if (cols.back() < 0) throw InputError(where + "the header has no column '" + xyz[k] + "'");
  }
  for (int k = 0; k < 3; ++k) cols.push_back(col(eul[k]));
  if ((cols[3] < 0) != (cols[4] < 0) || (cols[3] < 0) != (cols[5] < 0))
    throw InputError(where + "e1_deg, e2_deg, e3_deg must come together");
  joint_columns(names, where, expected, col, cols, units);
  return cols;
}

// A decimal number as a CSV field holds it: sign, digits, point, exponent (no hex, no inf/nan words).
bool plain_decimal(const std::string& t) {
  std::size_t i = 0, digits = 0;
  if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
  while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) ++i, ++digits;
  if (i < t.size() && t[i] == '.') ++i;
  while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) ++i, ++digits;
  if (digits == 0) return false;
  if (i < t.size() && (t[i] == 'e' || t[i] == 'E')) {
    ++i;
    if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
    const std::size_t e = i;
    while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) ++i;
    if (i == e) return false;
  }
  return i == t.size();
}

// Text from the input as a message may show it: printable ASCII kept, every other byte as \xNN (an
// escape sequence or a bell echoed to a terminal is a bug), at most 40 characters and "...".
std::string shown(const std::string& text) {
  std::string out;
  for (const char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    if (out.size() >= 40) return out + "...";
    if (c >= 32 && c < 127) {
      out += ch;
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02X", c);
      out += buf;
    }
  }
  return out;
}

// The numbers of one line; false with a reason for a bad field.
bool fields(const std::string& raw, std::vector<double>& v, std::string& why) {
  if (raw.find('\0') != std::string::npos) {
    why = "a NUL byte in the line";
    return false;
  }
  std::size_t start = 0;
  while (true) {  // every field, the one after a trailing comma included (it is empty: an error)
    const std::size_t comma = raw.find(',', start);
    const std::string tok = raw.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    const auto b = tok.find_first_not_of(" \t\r"), e = tok.find_last_not_of(" \t\r");
    if (b == std::string::npos) {
      why = "empty field";
      return false;
    }
    const std::string t = tok.substr(b, e - b + 1);
    if (!plain_decimal(t)) {
      why = "'" + shown(t) + "' is not a number";
      return false;
    }
    const double x = std::strtod(t.c_str(), nullptr);
    if (!std::isfinite(x)) {
      why = "'" + shown(t) + "' is not finite";
      return false;
    }
    v.push_back(x);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return true;
}

// Physical ranges of the fields: a position beyond a kilometre or an angle beyond 10^5 degrees is
// a corrupt line, not a target (and would overflow in the conversion to SI).
constexpr double kMaxAbsMm = 1e6;
constexpr double kMaxAbsDeg = 1e5;

bool in_range(double x, double limit, const char* what, std::string& why) {
  if (std::abs(x) <= limit) return true;
  std::ostringstream os;
  os << what << " " << x << " is outside +-" << limit;
  why = os.str();
  return false;
}

bool parse_line(const std::string& raw, const std::vector<int>& cols, const std::vector<double>& units, int pose_col,
                bool named, Target& t, std::string& why) {
  std::vector<double> v;
  if (!fields(raw, v, why)) return false;
  if (named && pose_col >= 0 && pose_col < static_cast<int>(v.size())) {
    const double p = v[static_cast<std::size_t>(pose_col)];
    if (p != std::floor(p) || std::abs(p) > 1e15) {
      std::ostringstream os;
      os << "pose " << p << " is not a whole number";
      why = os.str();
      return false;
    }
    t.pose = static_cast<long long>(p);
  }
  auto at = [&](int c) { return v[static_cast<std::size_t>(c)]; };
  auto within = [&](std::size_t from, std::size_t to, double limit, const char* what) {
    for (std::size_t k = from; k < to && k < cols.size(); ++k)
      if (cols[k] >= 0 && !in_range(at(cols[k]), limit, what, why)) return false;
    return true;
  };
  if (!named) {
    if (v.size() != 3 && v.size() != 6) {
      why = std::to_string(v.size()) + " values, expected 3 (x,y,z) or 6 (x,y,z,e1,e2,e3)";
      return false;
    }
    for (std::size_t k = 0; k < v.size(); ++k)
      if (!in_range(v[k], k < 3 ? kMaxAbsMm : kMaxAbsDeg, k < 3 ? "position [mm]" : "angle [deg]", why)) return false;
    t.has_orientation = v.size() == 6;
    t.T = comau::pos_to_transform({v[0], v[1], v[2], t.has_orientation ? v[3] : 0.0, t.has_orientation ? v[4] : 0.0,
                                   t.has_orientation ? v[5] : 0.0, ""});
    return true;
  }
  const int need = *std::max_element(cols.begin(), cols.end());
  if (static_cast<int>(v.size()) < need + 1) {
    why = std::to_string(v.size()) + " values, the header names at least " + std::to_string(need + 1);
    return false;
  }
  if (!within(0, 3, kMaxAbsMm, "position [mm]") || !within(3, 6, kMaxAbsDeg, "angle [deg]")) return false;
  const std::size_t nj = cols.size() - 6;
  for (std::size_t k = 0; k < nj; ++k) {
    const bool mm = units[k] < 0.01;
    if (!in_range(at(cols[6 + k]), mm ? kMaxAbsMm : kMaxAbsDeg, mm ? "joint [mm]" : "angle [deg]", why)) return false;
  }
  t.q_seed.resize(static_cast<Eigen::Index>(nj));
  for (std::size_t k = 0; k < nj; ++k) t.q_seed[static_cast<Eigen::Index>(k)] = at(cols[6 + k]) * units[k];
  t.has_orientation = cols[3] >= 0;
  const bool e = t.has_orientation;
  t.T = comau::pos_to_transform({at(cols[0]), at(cols[1]), at(cols[2]), e ? at(cols[3]) : 0.0, e ? at(cols[4]) : 0.0,
                                 e ? at(cols[5]) : 0.0, ""});
  return true;
}

}  // namespace

bool TargetReader::next(Target& t, BadLine& bad) {
  std::string line;
  bad = BadLine{};
  while (std::getline(in_, line)) {
    ++no_;
    const auto b = line.find_first_not_of(" \t\r");
    if (b == std::string::npos || line[b] == '#') continue;
    if (!any_ && !header_seen_ && std::isalpha(static_cast<unsigned char>(line[b])) && is_header(line)) {
      header_seen_ = named_ = true;  // pick the columns by name, e.g. a measurement CSV
      cols_ = header_columns(line, no_, pose_col_, joint_columns_, joint_units_);
      continue;
    }
    any_ = true;
    t = Target{};
    t.line = no_;
    t.pose = ++ordinal_;
    std::string why;
    if (!parse_line(line, cols_, joint_units_, pose_col_, named_, t, why)) bad = {no_, why.size() > 200 ? why.substr(0, 200) + "..." : why};
    return true;
  }
  return false;
}

TargetFile read_targets(std::istream& in, std::vector<std::string> joint_columns) {
  TargetFile out;
  TargetReader r(in, std::move(joint_columns));
  Target t;
  BadLine bad;
  while (r.next(t, bad)) {
    if (bad.line) out.bad.push_back(bad);
    else out.targets.push_back(t);
  }
  return out;
}

}  // namespace elmcal::controller
