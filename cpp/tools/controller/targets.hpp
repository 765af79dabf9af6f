#pragma once
// elmcal-controller: the target reader. Targets are read before the loop (the loop does no I/O).
#include <elmcal/types.hpp>

#include <istream>
#include <string>
#include <vector>

namespace elmcal::controller {

//! One target pose of the file.
struct Target {
  int line = 0;                       //!< line number in the file
  Transform T = Transform::Identity();  //!< target TCP pose in the target frame [m]
  bool has_seed = false;              //!< the line gave j1_deg..j6_deg
  Vector6 q_seed = Vector6::Zero();   //!< that configuration [rad]: the IK seed of this target
};

//! A line that was skipped, and why.
struct BadLine {
  int line = 0;
  std::string reason;
};

struct TargetFile {
  std::vector<Target> targets;
  std::vector<BadLine> bad;
};

//! Read targets: bare lines x,y,z[,e1,e2,e3] [mm, ZYZ deg], or a CSV whose header names x_mm,y_mm,z_mm
//! (and optionally e1_deg,e2_deg,e3_deg and j1_deg..j6_deg) in any order; '#' lines are comments.
//! `orientation_deg` is used where a line gives none. Bad lines are collected, not fatal.
//! \throws InputError for a header that lacks x_mm/y_mm/z_mm or splits a group of columns.
TargetFile read_targets(std::istream& in, const double orientation_deg[3]);

}  // namespace elmcal::controller
