#pragma once
//! \file calibrate.hpp
//! From measurements to a Calibration, one pipeline: registration of the
//! measurement frame (Kabsch, then least squares through the nominal chain) ->
//! kinematic identification -> joint errors (harmonic series, gravity compliance:
//! ridge through the Jacobian, K and alphas by CV) -> a learned residual. Every
//! candidate is scored on the same folds, random ones (interpolation) and blocked
//! ones (a joint's range half, a workspace cluster: extrapolation), each fold
//! refitting every stage on its training rows. A candidate is eligible only when
//! it is no worse than the stage it builds on, on both kinds of fold, down to the
//! nominal; the eligible one with the smallest geometric mean of its random- and blocked-fold
//! mean errors is fitted on all the data. Units: SI in, SI out.

#include <elmcal/calibration/calibration.hpp>

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace elmcal {

//! The candidates calibrate() knows, in the order it reports them (simplest first).
const std::vector<std::string>& calibration_candidates();

struct CalibrateOptions {
  std::vector<std::string> candidates = calibration_candidates();  //!< subset of calibration_candidates()
  int folds = 5;                          //!< random CV folds (>= 2)
  bool blocked_cv = true;                 //!< also score on blocked folds (extrapolation)
  double blocked_min_range_deg = 20.0;    //!< joints whose range is at least this get range-half folds
  int workspace_clusters = 4;             //!< workspace clusters as blocked folds (k-means; < 2: none)
  int max_blocked_rows = 3000;            //!< rows of the blocked folds, evenly spaced
  int max_blocked_identification_poses = 1000;  //!< per blocked fold, evenly spaced
  //! Hold out every Nth pose (the last of each group of N) for an honest report: fitted on none,
  //! the chosen, nominal and kinematic models scored on them (CalibrateReport::holdout). 0: none.
  int holdout_every = 0;
  std::string data_name;                  //!< where the poses came from (the report names it)
  std::string measurements_note;          //!< what the measured points are, in words (the report keeps it)
  int max_identification_poses = 3000;    //!< per fold, evenly spaced: bounds the time of a fold's identification
  int max_residual_poses = 3000;          //!< training rows of a learned residual, evenly spaced
  double huber_m = 0.0;                   //!< robust loss threshold [m] (0: least squares)
  std::uint64_t seed = 0;                 //!< folds and ELM weights
  //! A hint of the measured point on the tip link [m]: the registration starts from it and from
  //! others of its own (register_frame), so a wrong hint costs nothing.
  Vector3 tool_start_m = Vector3::Zero();
  //! Per pose, the stated standard deviation of its measurement [m] (N, or empty: all alike): the
  //! registration and the kinematic identification weigh a pose's points by it, together with the
  //! error the model leaves (identify()).
  VectorX pose_std_m;
  IdentificationOptions identification;  //!< the kinematic stage (its huber_m is huber_m above)
  JointErrorOptions joint_errors;
  //! Learned residual: hidden sizes (capped at N/2). 320 is left out: on IPA Series A it gave the same
  //! out-of-fold error as 160 (0.0633 against 0.0636 mm) at three times the cost.
  std::vector<int> hidden_grid = {10, 20, 40, 80, 160};
  std::vector<double> alpha_grid = {1e-8, 1e-6, 1e-4, 1e-2, 1.0};  //!< learned residual: ridge alphas
  double domain_margin = 0.05;            //!< learned residual's domain: range margin (fraction)
  double domain_distance_factor = 2.0;    //!< ... and nearest-sample distance factor
  //! Physics of a learned residual: its largest correction inside its domain (at its training
  //! inputs and at points scattered around them out to the domain's nearest-sample distance) at
  //! most this times the largest residual it was fitted on; a fold's residual beyond it makes its
  //! candidate not eligible (it invents errors between the poses it saw).
  double residual_max_extrapolation = 3.0;
  //! Called with a stage name and a fraction done in [0, 1] (may be empty).
  std::function<void(const std::string&, double)> progress;
};

//! Out-of-fold errors of one candidate [m] (norms of measured - predicted).
struct CandidateScore {
  std::string kind;
  double mean_m = 0, rms_m = 0, p95_m = 0, max_m = 0;  //!< random folds
  double blocked_mean_m = 0;       //!< mean over the blocked folds' test rows (0 without blocked folds)
  std::vector<double> fold_mean_m; //!< per fold (CalibrateReport::fold_names)
  std::string base;                //!< the stage it builds on ("" for nominal)
  bool eligible = true;            //!< no worse than its base on random and blocked folds (and its base eligible)
  std::string note;                //!< why not eligible
  double time_s = 0;  //!< time spent fitting this candidate over the folds
  //! A learned residual's worst fold: its largest correction inside its domain and the largest
  //! residual it was fitted on [m] (0, 0 without a learned residual)
  double residual_peak_m = 0, residual_fitted_m = 0;
};

//! Errors of one model on the held-out poses [m].
struct HoldoutScore {
  std::string kind;
  double mean_m = 0, rms_m = 0, p95_m = 0, max_m = 0;
};

struct CalibrateReport {
  std::vector<CandidateScore> cv;   //!< in the order of the candidates
  std::string chosen;
  std::string reason;               //!< why it was chosen, in words
  int n = 0, folds = 0;
  std::vector<std::string> fold_names;  //!< every fold, random then blocked
  std::vector<bool> fold_blocked;
  double registration_rms_m = 0;
  Vector3 tool_point_m = Vector3::Zero();      //!< the measured point on the tip link the registration found [m]
  Vector3 tool_point_std_m = Vector3::Zero();  //!< ... its standard error per axis [m]
  std::optional<IdentificationResult> identification;  //!< kinematic stage on all the data (when a candidate used it)
  //! The joint-error fit of the chosen candidate (or of joint_harmonics) on all the data, when one used it.
  std::optional<JointErrorFit> joint_errors;
  std::vector<std::pair<std::string, JointErrorFit>> joint_error_fits;  //!< every variant fitted, by candidate
  std::vector<HoldoutScore> holdout;  //!< nominal, kinematic and the chosen one on the held-out poses
  int n_holdout = 0, holdout_every = 0;
  std::string data_name;
  std::string measurements_note;  //!< CalibrateOptions::measurements_note
  int points_per_pose = 1;        //!< K: the measured points of the body per pose
  bool pose_std = false;          //!< the poses were weighted by their stated standard deviations
  double time_s = 0;
  //! The report as the calibration file stores it (JSON, mm and degrees, units in the keys).
  std::string to_json() const;
};

struct CalibrateResult {
  std::shared_ptr<const Calibration> calibration;
  CalibrateReport report;
  //! The kinematic candidate identified alone on the same (training) poses, when the candidates include
  //! it and it is not the choice (else the same as `calibration`): the best a URDF can express (the
  //! chosen model's kinematic stage was fitted together with terms a URDF does not carry).
  std::shared_ptr<const Calibration> kinematic;
};

//! Calibrate `nominal` from joints Q (N x dof) [rad] and measured points P (N x 3) [m]
//! in the measurement frame; or N x 3K: K points of one rigid body on the tip per pose (point 1,
//! the TCP the models predict and compensate, in the first three columns), each with its own offset
//! on the tip link found by the registration. All K points enter the registration and the kinematic
//! identification; the joint-error fit, the learned residual and the scores are point 1's. A 6-D
//! measurement (a point and an orientation) is such a body: the point and three points along the
//! measured axes (orientation_points in the Python package). \throws InputError on bad shapes, non-finite values,
//! too few poses or unknown candidates.
CalibrateResult calibrate(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                          const Eigen::Ref<const MatrixX>& P, const CalibrateOptions& options = {});

//! One candidate fitted on all the data, without the candidates' CV (the joint
//! errors still choose K and alphas by their own random and blocked CV).
std::shared_ptr<const Calibration> fit_candidate(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                                 const Eigen::Ref<const MatrixX>& P, const std::string& kind,
                                                 const CalibrateOptions& options = {});

//! The nominal URDF with the calibration's identified joint origin changes and zero offsets (a
//! zero offset folded into the origin rotation about the joint axis), as text; `note` (optional)
//! as an XML comment at its top (what it is, what it was measured to do).
std::string calibrated_urdf(const Calibration& calibration, const std::string& note = "");

//! What a file is, from its text: "elmcal-calibration", "elmcal-model" or "" (neither).
std::string detect_format(const std::string& text);

//! Rigid transform (R, t) minimising sum |R a_i + t - b_i|^2 (Kabsch, no scale); rows are points.
Transform kabsch(const Eigen::Ref<const MatrixX>& A, const Eigen::Ref<const MatrixX>& B);

//! Measurement frame -> base and the measured point on the tip link, found without a guess: least
//! squares through the chain (base and tool point) from several starts of the point (the hint
//! `tool_hint_m`, the flange, tool_point_linear, 100 mm out along each flange axis), each after a
//! Kabsch fit; the best of them (on at most 600 evenly spaced poses) refined on all.
IdentificationResult register_frame(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                    const Eigen::Ref<const MatrixX>& P, const Vector3& tool_hint_m,
                                    double huber_m = 0.0);
//! The same with K points of a rigid body per pose (P: N x 3K, point k in columns 3k..3k+2): point 1
//! as above, then the others given that registration (linear: no start), then all together
//! (IdentificationResult::other_points); `pose_std_m` (N or empty) weighs the poses as identify() does.
IdentificationResult register_frame(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q,
                                    const Eigen::Ref<const MatrixX>& P, const Vector3& tool_hint_m, double huber_m,
                                    const Eigen::Ref<const VectorX>& pose_std_m);

//! A linear estimate of the measured point on the tip link [m]: P_i = R (R_i p + o_i) + t with
//! w_al = R[:, a] p_l is linear in R, t and w (one least-squares problem per coordinate), R projected
//! on the rotations and p read off w. Rough (the nominal chain, and p is poorly determined when the
//! tip's orientation hardly varies), but no start is needed.
Vector3 tool_point_linear(const RobotModel& nominal, const Eigen::Ref<const MatrixX>& Q, const Eigen::Ref<const MatrixX>& P);

}  // namespace elmcal
