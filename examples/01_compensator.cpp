// 01 (C++): what a controller vendor links: load the robot and a model file,
// compensate one target in the thesis's user frame, allocation-free.
// Usage: example_compensator MODEL.json   (a model from `elmcal fit ... --robot ns12-185`)
#include <elmcal/compensation/compensator.hpp>

#include <cstdio>

int main(int argc, char** argv) {
  const elmcal::AnalyticIK ik(elmcal::RobotModel::preset("ns12-185"));
  const elmcal::Transform uframe = elmcal::comau::pos_to_transform({0, 0, 0, 0, 0, 30, ""});
  const elmcal::Transform T = elmcal::comau::pos_to_transform({1354, -18, 764, 0, 90, 0, ""});
  elmcal::Vector6 q;
  if (ik.solve(uframe * T, elmcal::comau::parse_cnfg("W"), q) != elmcal::IkStatus::Ok) return 1;
  std::printf("JNT(%.3f, %.3f, %.3f, %.3f, %.3f, %.3f)\n", q[0] * 57.29577951308232, q[1] * 57.29577951308232,
              q[2] * 57.29577951308232, q[3] * 57.29577951308232, q[4] * 57.29577951308232, q[5] * 57.29577951308232);
  if (argc < 2) return 0;
  auto robot = std::make_shared<const elmcal::RobotModel>(elmcal::RobotModel::preset("ns12-185"));
  const elmcal::Compensator comp = elmcal::Compensator::from_model_file(argv[1], {}, robot, uframe);
  elmcal::CompensatorInput in;
  in.T_frame_target = T;
  in.q_seed = q;
  elmcal::CompensatorOutput out;
  const elmcal::CompStatus st = comp.update(in, out);
  const elmcal::Vector3 c = out.T_frame_command.translation() * 1000.0;
  std::printf("status %s, command (%.3f, %.3f, %.3f) mm, %d iterations, %.2f us\n", elmcal::to_string(st), c.x(), c.y(),
              c.z(), out.iterations, out.calculation_duration_us);
  return st == elmcal::CompStatus::Ok ? 0 : 2;
}
