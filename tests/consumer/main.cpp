// Prints the POS of the thesis's Appendix A point 1 from its joints.
#include <elmcal/elmcal.hpp>  // the whole core, by concept

#include <cmath>
#include <cstdio>

int main() {
  const elmcal::RobotModel robot = elmcal::RobotModel::preset("ns12-185");
  elmcal::Vector6 q;
  q << -29.154, 19.128, -119.231, 1.132, -48.365, -0.752;
  q *= M_PI / 180.0;
  elmcal::comau::Frames frames;
  frames.uframe = elmcal::comau::pos_to_transform({0, 0, 0, 0, 0, 30, ""});
  const auto p = elmcal::comau::transform_to_pos(frames.uframe_tcp(robot.fk(q)));
  std::printf("POS(%.2f, %.2f, %.2f, %.2f, %.2f, %.2f)\n", p.x_mm, p.y_mm, p.z_mm, p.e1_deg, p.e2_deg, p.e3_deg);
  return 0;
}
