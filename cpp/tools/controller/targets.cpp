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

// The numbers of one line; false with a reason for a bad field.
bool fields(const std::string& raw, std::vector<double>& v, std::string& why) {
  std::stringstream ss(raw);
  std::string tok;
  while (std::getline(ss, tok, ',')) {
    const auto b = tok.find_first_not_of(" \t\r");
    if (b == std::string::npos) {
      why = "empty field";
      return false;
    }
    char* end = nullptr;
    const double x = std::strtod(tok.c_str() + b, &end);
    if (end == tok.c_str() + b || (*end != '\0' && std::strspn(end, " \t\r") != std::strlen(end))) {
      why = "'" + tok + "' is not a number";
      return false;
    }
    if (!std::isfinite(x)) {
      why = "'" + tok + "' is not finite";
      return false;
    }
    v.push_back(x);
  }
  return true;
}

bool parse_line(const std::string& raw, const double* ori, const Columns& cols, Target& t, std::string& why) {
  std::vector<double> v;
  if (!fields(raw, v, why)) return false;
  auto at = [&](int c) { return v[static_cast<std::size_t>(c)]; };
  if (!cols.named) {
    if (v.size() != 3 && v.size() != 6) {
      why = std::to_string(v.size()) + " values, expected 3 (x,y,z) or 6 (x,y,z,e1,e2,e3)";
      return false;
    }
    const bool e = v.size() == 6;
    t.T = comau::pos_to_transform({v[0], v[1], v[2], e ? v[3] : ori[0], e ? v[4] : ori[1], e ? v[5] : ori[2], ""});
    return true;
  }
  int need = std::max({cols.xyz[0], cols.xyz[1], cols.xyz[2], cols.e[0], cols.e[1], cols.e[2]});
  for (int k = 0; k < 6; ++k) need = std::max(need, cols.j[k]);
  if (static_cast<int>(v.size()) < need + 1) {
    why = std::to_string(v.size()) + " values, the header names at least " + std::to_string(need + 1);
    return false;
  }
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
    if (out.targets.empty() && out.bad.empty() && !header_seen && std::isalpha(static_cast<unsigned char>(line[b]))) {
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
