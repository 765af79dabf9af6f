#include <elmcal/kinematics/comau.hpp>
#include <elmcal/core/error.hpp>

#include <cctype>
#include <cstdlib>
#include <cmath>

namespace elmcal::comau {

namespace {
constexpr double kDeg = M_PI / 180.0;
}

Config Config::from_branch(int b) noexcept {
  Config c;
  c.shoulder_back = (b & 4) != 0;
  c.elbow_down = (b & 2) != 0;
  c.wrist_flip = (b & 1) != 0;
  return c;
}

Config parse_cnfg(const std::string& s) {
  Config c;
  std::size_t i = 0;
  auto fail = [&](const std::string& why) {
    throw InputError("cnfg '" + s + "': " + why + " at position " + std::to_string(i + 1));
  };
  while (i < s.size()) {
    const char ch = static_cast<char>(std::toupper(static_cast<unsigned char>(s[i])));
    if (ch == ' ' || ch == ',' || ch == '\t') {
      ++i;
    } else if (ch == 'S' || ch == 'E' || ch == 'W') {
      bool& flag = ch == 'S' ? c.shoulder_back : ch == 'E' ? c.elbow_down : c.wrist_flip;
      if (flag) fail(std::string("flag '") + ch + "' given twice");
      flag = true;
      ++i;
    } else if (ch == 'T') {
      if (i + 2 >= s.size() || (s[i + 1] != '4' && s[i + 1] != '6') || s[i + 2] != ':')
        fail("expected a turn token 'T4:n' or 'T6:n'");
      const bool four = s[i + 1] == '4';
      std::size_t j = i + 3;
      std::size_t k = j;
      if (k < s.size() && (s[k] == '-' || s[k] == '+')) ++k;
      const std::size_t digits = k;
      while (k < s.size() && std::isdigit(static_cast<unsigned char>(s[k]))) ++k;
      if (k == digits) fail("turn token without a number");
      // at most 6 digits: |n| <= 999999 turns (no overflow of int, and far beyond any joint's range)
      if (k - digits > 6) fail("turn number '" + s.substr(j, k - j) + "' is out of range (at most 6 digits)");
      const int n = static_cast<int>(std::strtol(s.substr(j, k - j).c_str(), nullptr, 10));
      if (four) {
        c.has_turn4 = true;
        c.turn4 = n;
      } else {
        c.has_turn6 = true;
        c.turn6 = n;
      }
      i = k;
    } else {
      fail(std::string("unknown character '") + s[i] + "' (expected S, E, W, T4:n, T6:n)");
    }
  }
  return c;
}

std::string format_cnfg(const Config& c) {
  std::string s;
  auto add = [&s](const std::string& t) { s += (s.empty() ? "" : " ") + t; };
  if (c.shoulder_back) add("S");
  if (c.elbow_down) add("E");
  if (c.wrist_flip) add("W");
  if (c.has_turn4) add("T4:" + std::to_string(c.turn4));
  if (c.has_turn6) add("T6:" + std::to_string(c.turn6));
  return s;
}

int turn_of(double q) noexcept {
  // n with q in (-pi + 2 pi n, pi + 2 pi n]
  return static_cast<int>(std::ceil((q - M_PI) / (2 * M_PI)));
}

Matrix3 zyz_to_matrix(double e1, double e2, double e3) noexcept {
  return (Eigen::AngleAxisd(e1, Vector3::UnitZ()) * Eigen::AngleAxisd(e2, Vector3::UnitY()) *
          Eigen::AngleAxisd(e3, Vector3::UnitZ()))
      .toRotationMatrix();
}

Vector3 matrix_to_zyz(const Matrix3& R) noexcept {
  const double s2 = std::hypot(R(0, 2), R(1, 2));
  const double e2 = std::atan2(s2, R(2, 2));
  if (s2 < 1e-12) {
    // Gimbal (e2 = 0 or 180): R = Rz(e1 -+ e3) diag(1 or -1, 1, ...); put everything into e1.
    return Vector3(std::atan2(-R(0, 1), R(1, 1)), e2, 0.0);
  }
  return Vector3(std::atan2(R(1, 2), R(0, 2)), e2, std::atan2(R(2, 1), -R(2, 0)));
}

Transform pos_to_transform(const Pos& p) {
  const double v[6] = {p.x_mm, p.y_mm, p.z_mm, p.e1_deg, p.e2_deg, p.e3_deg};
  const char* names[6] = {"x", "y", "z", "e1", "e2", "e3"};
  for (int i = 0; i < 6; ++i)
    if (!std::isfinite(v[i])) throw InputError(std::string("POS: ") + names[i] + " is not finite");
  Transform T = Transform::Identity();
  T.linear() = zyz_to_matrix(p.e1_deg * kDeg, p.e2_deg * kDeg, p.e3_deg * kDeg);
  T.translation() = Vector3(p.x_mm, p.y_mm, p.z_mm) / 1000.0;
  return T;
}

Pos transform_to_pos(const Transform& T, const std::string& cnfg) {
  const Vector3 e = matrix_to_zyz(T.linear()) / kDeg;
  const Vector3 t = T.translation() * 1000.0;
  return Pos{t.x(), t.y(), t.z(), e[0], e[1], e[2], cnfg};
}

Transform Frames::base_flange(const Transform& T_uframe_tcp) const {
  return base.inverse() * uframe * T_uframe_tcp * tool.inverse();
}

Transform Frames::uframe_tcp(const Transform& T_base_flange) const {
  return uframe.inverse() * base * T_base_flange * tool;
}

}  // namespace elmcal::comau
