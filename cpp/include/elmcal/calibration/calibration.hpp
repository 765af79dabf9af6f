#pragma once
//! \file calibration.hpp
//! One calibration model for everything that predicts where the robot really
//! goes: the nominal URDF (embedded), the identified kinematic parameters (the
//! calibrated chain), per-joint harmonic transmission errors, an optional learned
//! residual with its domain, the registration T_meas_base, the measured point on
//! the tip link, and the cell the calibration is used in. Immutable once built and
//! shared (std::shared_ptr<const Calibration>) by whoever uses it: evaluation,
//! the Compensator, the controller, the bindings.
//!
//! Prediction (SI): p_base(q) = T_base_tip(q + dq(q)) * p_tip + R_base_res * r(x(q)),
//! dq from the joint harmonics and the gravity compliance, r the learned residual [mm -> m];
//! p_meas = T_meas_base * p_base. A term outside its domain fades to the calibration without it
//! (its correction of the kinematic stage taken off with it): continuously, over its fade width.
//!
//! The file (`elmcal-calibration`, version 2, JSON, mm and degrees, names carry
//! units) is described in the README; version-1 files still load.

#include <elmcal/calibration/domain.hpp>
#include <elmcal/elm/elm.hpp>
#include <elmcal/calibration/identification.hpp>
#include <elmcal/calibration/joint_errors.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace elmcal {


//! Where targets live and how the controller picks its arm configuration.
struct CalibrationCell {
  //! true: targets are given in the measurement (tracker) frame; false: in the user frame below.
  bool targets_in_measurement_frame = true;
  Transform T_base_uframe = Transform::Identity();  //!< user frame in the robot's base frame [m]
  std::string cnfg;                                //!< arm configuration flags (Comau), "" = nearest to the seed
  Vector3 orientation_zyz_deg{0.0, 90.0, 0.0};     //!< TCP orientation of targets that give none [deg]
};

//! What a learned residual takes as input.
enum class ResidualInputs {
  Joints,  //!< the joints [deg]
  Point,   //!< the point the kinematic part predicts [mm], in the residual's frame
};
//! "joints_deg" or "point_mm" (the file's names).
const char* residual_inputs_name(ResidualInputs i) noexcept;

//! A learned residual: outputs (dx, dy, dz) [mm] in its frame, valid inside its domain.
struct LearnedResidual {
  Elm elm;
  ResidualInputs inputs = ResidualInputs::Joints;
  Transform T_base_frame = Transform::Identity();  //!< frame of point inputs and of the outputs, in the base frame
  Domain domain;                                   //!< over `domain_inputs`, in their units (deg or mm)
  ResidualInputs domain_inputs = ResidualInputs::Joints;  //!< what the domain is over
  std::vector<int> input_joints;  //!< Joints inputs: which joints (0-based) feed the ELM; empty: all
};

//! Status bits of one prediction.
struct PredictionFlags {
  bool joints_in_range = true;       //!< every harmonic series inside its coverage
  bool residual_in_domain = true;    //!< the learned residual inside its domain (not fading)
  double residual_weight = 1.0;      //!< the share of the learned residual applied (Domain::weight; Skip)
  bool compliance_in_domain = true;  //!< the gravity compliance inside the loads it was fitted on
  std::uint32_t uncovered = 0;       //!< bit j: joint j's series (and its correction) faded or left out (Skip)
  bool ok() const noexcept { return joints_in_range && residual_in_domain && compliance_in_domain; }
};

//! The parts of a calibration that did not apply (outside their domains): "" when every part did,
//! else '+'-joined "series_j2" (joint 2's series, 1-based; "series" when no joint is named),
//! "compliance", "residual": where each part faded to the stage it builds on (Skip) or was held at
//! its edge (Clamp). The word a commands file and a report carry per target.
std::string outside_parts(const PredictionFlags& f);

class Calibration {
 public:
  //! Everything a calibration is made of (see the members' accessors).
  struct Parts {
    std::string kind = "nominal";  //!< e.g. "kinematic", "joint_harmonics", "joint_harmonics+learned"
    std::string nominal_urdf;      //!< the nominal robot's URDF text
    std::string base_link, tip_link;
    std::vector<ParamEstimate> parameters;  //!< identified kinematic parameters (joint ones build the chain)
    Transform T_meas_base = Transform::Identity();
    Transform T_tip_tool = Transform::Identity();  //!< the measured point / TCP on the tip link [m]
    //! The other measured points of the rigid body on the tip link [m] (points 2..K of measurements
    //! with several points or a 6-D pose per pose; empty for one). The models predict point 1.
    std::vector<Vector3> other_points;
    JointErrorModel joint_errors;
    std::optional<LearnedResidual> residual;
    CalibrationCell cell;
    //! Joint configurations [rad] the calibration was measured in (M x dof, a subsample): where
    //! a compensator without a seed starts (the measured configuration nearest the target).
    MatrixX reference_joints;
    std::string report_json = "{}";  //!< what produced it (CV table, hold-out, data): stored verbatim
  };

  //! \throws UrdfError / InputError when the parts do not fit together.
  static std::shared_ptr<const Calibration> create(Parts parts);
  //! Read a calibration file (version 2 or 1). For version 1 files whose nominal
  //! robot is not embedded, the nominal is looked up among the presets by digest.
  //! \throws Error naming the file, the field and what was expected.
  static std::shared_ptr<const Calibration> load(const std::string& path);
  static std::shared_ptr<const Calibration> from_json(const std::string& text, const std::string& source = "<string>");
  //! An error model of `elmcal fit` (model file version 1: an ELM on commanded xyz [mm]
  //! or joints [deg] in the user frame) as a calibration with the nominal chain.
  static std::shared_ptr<const Calibration> from_model_file(const std::string& path, const RobotModel& nominal,
                                                            const CalibrationCell& cell,
                                                            const Transform& T_flange_tcp = Transform::Identity());

  //! An error model e(x) [mm] learned on commanded points x [mm] (or joints [deg]) in the cell's
  //! user frame, measured there (what `elmcal fit` makes): the nominal chain with a learned residual.
  //! \throws InputError when the ELM, the domain and the inputs do not fit together.
  static std::shared_ptr<const Calibration> from_error_model(Elm elm, ResidualInputs inputs, Domain domain,
                                                             const RobotModel& nominal, const CalibrationCell& cell,
                                                             const Transform& T_flange_tcp = Transform::Identity());

  //! An error model with no robot (what `elmcal fit` makes without --robot): e(x) [mm] learned on
  //! inputs x (a file's nominal points [mm] or its joints [deg]), relative to the file's nominal
  //! points, in the file's frame. It predicts errors (predict_error), not points: what needs the
  //! robot's kinematics (predict from joints, compensation) is refused with a named error.
  static std::shared_ptr<const Calibration> robot_free_error_model(Elm elm, ResidualInputs inputs, Domain domain);
  //! True for robot_free_error_model().
  bool robot_free() const noexcept { return !nominal_; }
  //! The learned error [m] at inputs X (N x inputs, in the model's units: mm or deg) and whether each
  //! row lies inside its domain. \throws InputError without a learned residual or on a wrong shape.
  MatrixX predict_error(const Eigen::Ref<const MatrixX>& X, std::vector<bool>* inside = nullptr,
                        DomainPolicy policy = DomainPolicy::Skip) const;

  std::string to_json() const;
  //! Write atomically. \throws Error naming the path; the old file is left as it was.
  void save(const std::string& path) const;

  //! The same calibration seen from another tracker set-up.
  std::shared_ptr<const Calibration> with_registration(const Transform& T_meas_base) const;
  //! The same calibration registered anew on measured points P (N x 3, the new measurement frame)
  //! [m] at joints Q (N x dof) [rad], as a calibration carried to another set-up is: the poses where
  //! its joint-error term applies (at least half) register it, the others register the calibration
  //! without the term (as its kinematic stage re-registered on them would be: the two need not sit in
  //! the same frame outside the poses the term was fitted on). A group of fewer than 6 poses takes the
  //! other's registration and the relation of the two this calibration has. Without a joint-error term:
  //! one rigid fit (Kabsch) on all. \throws InputError for fewer than 3 poses or wrong shapes.
  std::shared_ptr<const Calibration> reregistered(const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P) const;
  //! The same with another cell.
  std::shared_ptr<const Calibration> with_cell(const CalibrationCell& cell) const;

  //! Predicted point in the base frame [m]. q has dof() entries. noexcept, allocation-free
  //! (dof() <= kMaxJoints). Not re-entrant when a learned residual is present (its ELM's scratch).
  //! NaN for a robot-free error model (it has no kinematics).
  Vector3 predict_base(const double* q, DomainPolicy policy = DomainPolicy::Skip,
                       PredictionFlags* flags = nullptr) const noexcept;
  //! The joint errors at q [rad]: dq (dof() entries) = harmonic series + gravity compliance, in full
  //! (predict_base applies them, q + dq through the chain, where the term applies and blends with the
  //! calibration without them where it fades). Returns false when a series was outside its coverage
  //! (its bit set in `uncovered`). noexcept, allocation-free.
  //! `base_tilt` (optional): the compliance's tilt of the whole arm about the base origin [rad].
  bool joint_errors_at(const double* q, double* dq, DomainPolicy policy = DomainPolicy::Skip,
                       std::uint32_t* uncovered = nullptr, Vector3* base_tilt = nullptr) const noexcept;
  //! As predict_base, with the learned residual's domain decision given (its nearest-sample search
  //! skipped): for iterations that move q by far less than the domain's scale (the compensator's
  //! fixed point). `flags` (optional): the joint-error term's flags at q (computed: they are cheap)
  //! and the residual's as given.
  Vector3 predict_base_known(const double* q, DomainPolicy policy, const PredictionFlags& known,
                             PredictionFlags* flags = nullptr) const noexcept;
  //! True when the prediction depends on the joints only through the nominal point (no
  //! identified joint parameters, no joint errors, a learned residual on the point with its
  //! domain over the point): then predict_from_point() gives it without joints (an error
  //! model of `elmcal fit`), and a compensator needs no IK inside its fixed point.
  bool point_only() const noexcept { return point_only_; }
  //! For point_only() calibrations: the predicted point [m] (base frame) where the nominal
  //! chain puts the tool at p_nominal [m] (base frame). noexcept, allocation-free.
  Vector3 predict_from_point(const Vector3& p_nominal, DomainPolicy policy, PredictionFlags* flags,
                             const PredictionFlags* known = nullptr) const noexcept;
  //! Predicted point in the measurement frame [m].
  Vector3 predict(const double* q, DomainPolicy policy = DomainPolicy::Skip, PredictionFlags* flags = nullptr) const noexcept;
  //! Batch versions: Q (N x dof) [rad] -> N x 3 [m]. \throws InputError on a wrong shape.
  MatrixX predict_base(const Eigen::Ref<const MatrixX>& Q, DomainPolicy policy = DomainPolicy::Skip) const;
  MatrixX predict(const Eigen::Ref<const MatrixX>& Q, DomainPolicy policy = DomainPolicy::Skip) const;
  //! Per row: true when joints and residual are inside their domains.
  std::vector<bool> in_domain(const Eigen::Ref<const MatrixX>& Q) const;

  const std::string& kind() const noexcept { return p_.kind; }
  //! What it is made of (to build a changed copy with create()).
  const Parts& parts() const noexcept { return p_; }
  //! The robot's joints (robot-free: the joint inputs of the error model, or 0).
  int dof() const noexcept { return dof_; }
  //! \throws InputError for a robot-free error model.
  const RobotModel& nominal() const;
  std::shared_ptr<const RobotModel> nominal_ptr() const noexcept { return nominal_; }
  //! The calibrated chain (nominal + identified joint parameters, every series' correction
  //! included), no base or tool transform. \throws InputError for a robot-free error model.
  const RobotModel& chain() const;
  //! The chain and measured point [m] that apply where the joint-error term does not (`uncovered`
  //! non-zero: a joint outside its series' coverage): its correction taken off the parameters, and
  //! `shift`, the registration change it owned taken off (a base-frame transform applied to the
  //! chain's point: shift * (chain.fk(q) * p_tip)); with `uncovered` 0, the calibrated chain.
  const RobotModel& chain_without(std::uint32_t uncovered, Vector3* p_tip = nullptr,
                                  Transform* shift = nullptr) const noexcept;
  const std::string& nominal_urdf_digest() const noexcept { return digest_; }
  const std::vector<ParamEstimate>& parameters() const noexcept { return p_.parameters; }
  const Transform& T_meas_base() const noexcept { return p_.T_meas_base; }
  const Transform& T_tip_tool() const noexcept { return p_.T_tip_tool; }
  const std::vector<Vector3>& other_points() const noexcept { return p_.other_points; }
  const JointErrorModel& joint_errors() const noexcept { return p_.joint_errors; }
  const std::optional<LearnedResidual>& residual() const noexcept { return p_.residual; }
  const CalibrationCell& cell() const noexcept { return p_.cell; }
  //! The target frame in the base frame: T_meas_base^-1 or the cell's user frame.
  Transform T_base_targets() const noexcept;
  const std::string& report_json() const noexcept { return p_.report_json; }
  //! The measured configurations (M x dof) [rad] and their nominal points (M x 3, base frame) [m].
  const MatrixX& reference_joints() const noexcept { return p_.reference_joints; }
  const MatrixX& reference_points() const noexcept { return reference_points_; }
  //! The reference configuration nearest T_base: its nominal TCP point, and its approach axis (the tip's z)
  //! with an opposite one counting like 0.5 m; false without any.
  //! noexcept, allocation-free.
  bool nearest_reference(const Transform& T_base, JointVector& q) const noexcept;

 private:
  explicit Calibration(Parts p);
  Vector3 predict_impl(const double* q, DomainPolicy policy, PredictionFlags* flags, const PredictionFlags* known) const noexcept;
  Parts p_;
  std::shared_ptr<const RobotModel> nominal_, chain_;
  // The chain with the joint-error term's correction (full_) and without it (bare_: where the term
  // does not apply; the registration change it owned taken off as a base-frame shift).
  struct Variant {
    std::shared_ptr<const RobotModel> chain;
    Vector3 p_tip = Vector3::Zero();
    Transform shift = Transform::Identity();
  };
  Variant full_, bare_;
  MatrixX reference_points_, reference_axes_;  // nominal TCP points and tip z axes of the references (base frame)
  // The joint-error term at q: dq (its series and compliance in full, held at their edges with Clamp)
  // and the share of it that applies (Skip: 1 inside its domain, fading to 0 beyond); flags filled.
  double term_at(const double* q, double* dq, DomainPolicy policy, PredictionFlags& fl, Vector3* base_tilt) const noexcept;
  std::string digest_;
  bool point_only_ = false;
  int dof_ = 0;
  void require_robot(const char* what) const;
  Vector3 residual_at(const Vector3& p, const double* qd, DomainPolicy policy, PredictionFlags& fl,
                      const PredictionFlags* known) const noexcept;
};

//! The nominal chain with the identified joint parameters of `params`
//! ("<joint>.origin_{x,y,z,rx,ry,rz}", "<joint>.zero"; base.* and tool.* are ignored).
//! \throws InputError for a parameter that names no joint of the chain.
RobotModel calibrated_chain(const RobotModel& nominal, const std::vector<ParamEstimate>& params);

//! The version this build writes.
constexpr int kCalibrationFormatVersion = 2;

}  // namespace elmcal
