#include "targets.hpp"

#include <elmcal/comau.hpp>
#include <elmcal/error.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>

namespace elmcal::controller {

namespace {

// Column positions of x, y, z (and e1, e2, e3 / j1..j6 when >= 0) in a line; positional by default.
struct Columns {
  int xyz[3] = {0, 1, 2};
  int e[3] = {3, 4, 5};
  int j[6] = {-1, -1, -1, -1, -1, -1};
  bool named = false;
};

// True when the line names x_mm, y_mm and z_mm: a header.
bool is_header(const std::string& line) {
  return line.find("x_mm") != std::string::npos && line.find("y_mm") != std::string::npos &&
         line.find("z_mm") != std::string::npos;
}

Columns header_columns(const std::string& line, int no) {
  std::vector<std::string> names;
  std::stringstream hs(line);
  std::string tok;
  while (std::getline(hs, tok, ',')) {
    const auto f = tok.find_first_not_of(" \t\r"), l = tok.find_last_not_of(" \t\r");
    names.push_back(f == std::string::npos ? "" : tok.substr(f, l - f + 1));
  }
  auto col = [&](const std::string& n) {
    const auto it = std::find(names.begin(), names.end(), n);
    return it == names.end() ? -1 : static_cast<int>(it - names.begin());
  };
  const std::string where = "targets line " + std::to_string(no) + ": ";
  Columns cols;
  cols.named = true;
  const char* xyz[3] = {"x_mm", "y_mm", "z_mm"};
  const char* eul[3] = {"e1_deg", "e2_deg", "e3_deg"};
  for (int k = 0; k < 3; ++k) {
    cols.xyz[k] = col(xyz[k]);
    if (cols.xyz[k] < 0) throw InputError(where + "the header has no column '" + xyz[k] + "'");
    cols.e[k] = col(eul[k]);
  }
  int nj = 0;
  for (int k = 0; k < 6; ++k) nj += (cols.j[k] = col("j" + std::to_string(k + 1) + "_deg")) >= 0;
  if (nj != 0 && nj != 6) throw InputError(where + "j1_deg..j6_deg must come together");
  if ((cols.e[0] < 0) != (cols.e[1] < 0) || (cols.e[0] < 0) != (cols.e[2] < 0))
    throw InputError(where + "e1_deg, e2_deg, e3_deg must come together");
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
      why = "'" + t + "' is not a decimal number";
      return false;
    }
    const double x = std::strtod(t.c_str(), nullptr);
    if (!std::isfinite(x)) {
      why = "'" + t + "' is not finite";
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

bool parse_line(const std::string& raw, const double* ori, const Columns& cols, Target& t, std::string& why) {
  std::vector<double> v;
  if (!fields(raw, v, why)) return false;
  auto at = [&](int c) { return v[static_cast<std::size_t>(c)]; };
  // The columns c[0..n) that are present (>= 0) within +-limit.
  auto within = [&](const int* c, int n, double limit, const char* what) {
    for (int k = 0; k < n; ++k)
      if (c[k] >= 0 && !in_range(at(c[k]), limit, what, why)) return false;
    return true;
  };
  if (!cols.named) {
    if (v.size() != 3 && v.size() != 6) {
      why = std::to_string(v.size()) + " values, expected 3 (x,y,z) or 6 (x,y,z,e1,e2,e3)";
      return false;
    }
    const bool e = v.size() == 6;
    const int mm[3] = {0, 1, 2}, deg[3] = {e ? 3 : -1, e ? 4 : -1, e ? 5 : -1};
    if (!within(mm, 3, kMaxAbsMm, "position [mm]") || !within(deg, 3, kMaxAbsDeg, "angle [deg]")) return false;
    t.T = comau::pos_to_transform({v[0], v[1], v[2], e ? v[3] : ori[0], e ? v[4] : ori[1], e ? v[5] : ori[2], ""});
    return true;
  }
  int need = std::max({cols.xyz[0], cols.xyz[1], cols.xyz[2], cols.e[0], cols.e[1], cols.e[2]});
  for (int k = 0; k < 6; ++k) need = std::max(need, cols.j[k]);
  if (static_cast<int>(v.size()) < need + 1) {
    why = std::to_string(v.size()) + " values, the header names at least " + std::to_string(need + 1);
    return false;
  }
  if (!within(cols.xyz, 3, kMaxAbsMm, "position [mm]") || !within(cols.e, 3, kMaxAbsDeg, "angle [deg]") ||
      !within(cols.j, 6, kMaxAbsDeg, "angle [deg]"))
    return false;
  if (cols.j[0] >= 0) {
    for (int k = 0; k < 6; ++k) t.q_seed[k] = at(cols.j[k]) * M_PI / 180.0;
    t.has_seed = true;
  }
  const bool e = cols.e[0] >= 0;
  t.T = comau::pos_to_transform({at(cols.xyz[0]), at(cols.xyz[1]), at(cols.xyz[2]), e ? at(cols.e[0]) : ori[0],
                                 e ? at(cols.e[1]) : ori[1], e ? at(cols.e[2]) : ori[2], ""});
  return true;
}

}  // namespace

TargetFile read_targets(std::istream& in, const double orientation_deg[3]) {
  TargetFile out;
  std::string line;
  int no = 0;
  bool header_seen = false;
  Columns cols;
  while (std::getline(in, line)) {
    ++no;
    const auto b = line.find_first_not_of(" \t\r");
    if (b == std::string::npos || line[b] == '#') continue;
    if (out.targets.empty() && out.bad.empty() && !header_seen && std::isalpha(static_cast<unsigned char>(line[b])) &&
        is_header(line)) {
      header_seen = true;  // pick the columns by name, e.g. a measurement CSV
      cols = header_columns(line, no);
      continue;
    }
    Target t;
    t.line = no;
    std::string why;
    if (parse_line(line, orientation_deg, cols, t, why)) out.targets.push_back(t);
    else out.bad.push_back({no, why});
  }
  return out;
}

}  // namespace elmcal::controller
