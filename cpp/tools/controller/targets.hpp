#pragma once
// elmcal-controller: the target reader. Targets are read before the loop (the loop does no I/O).
#include <elmcal/core/types.hpp>

#include <istream>
#include <string>
#include <vector>

namespace elmcal::controller {

//! One target pose of the file.
struct Target {
  int line = 0;                         //!< line number in the file
  long long pose = 0;                   //!< the pose column's value, else the n-th data line (1, 2, ...)
  Transform T = Transform::Identity();  //!< target TCP pose in the target frame [m]
  bool has_orientation = false;         //!< the line gave e1..e3 (else the orientation rule applies)
  JointVector q_seed;                   //!< the line's j1_deg/j1_mm..jn [rad, m] (the IK seed); empty: none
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

//! Reads targets one line at a time (a stream: memory independent of their number): bare lines
//! x,y,z[,e1,e2,e3] [mm, ZYZ deg], or a CSV whose header names x_mm,y_mm,z_mm (and optionally
//! e1_deg,e2_deg,e3_deg and the joints j1..jn, j<i>_deg for a rotation and j<i>_mm for a
//! translation) in any order; '#' lines are comments. With the robot's `joint_columns`
//! (RobotModel::joint_columns) a joint column of the other unit is refused by name.
class TargetReader {
 public:
  explicit TargetReader(std::istream& in, std::vector<std::string> joint_columns = {})
      : in_(in), joint_columns_(std::move(joint_columns)) {}
  //! The next target; false at the end. A bad line fills `bad` and returns true with
  //! bad.line != 0 (the caller skips it). \throws InputError for a header that lacks
  //! x_mm/y_mm/z_mm, names a column twice, or splits a group of columns.
  bool next(Target& t, BadLine& bad);

 private:
  std::istream& in_;
  std::vector<std::string> joint_columns_;  // the robot's (empty: either unit accepted)
  std::vector<double> joint_units_;         // per joint column read: file unit -> SI
  int no_ = 0;
  bool header_seen_ = false, any_ = false;
  std::vector<int> cols_;  // x, y, z, e1, e2, e3 (-1: absent), then the joints
  int pose_col_ = -1;      // the pose column (-1: none)
  long long ordinal_ = 0;  // data lines so far
  bool named_ = false;
};

//! Every target of a stream (tests, small files).
TargetFile read_targets(std::istream& in, std::vector<std::string> joint_columns = {});

}  // namespace elmcal::controller
