#pragma once
//! \file elmcal.hpp
//! Everything of elmcal's C++ core, by concept:
//! - core/: types (SI units), errors, the version, the one atomic file writer;
//! - kinematics/: the robot model from URDF, closed-form and numerical IK, Comau POS conventions;
//! - elm/: the Extreme Learning Machine and its model file;
//! - calibration/: the calibration model and its file, the pipeline that makes it (registration,
//!   identification, joint errors, learned residual), validity domains;
//! - compensation/: the real-time compensator and the target stream.
#include <elmcal/core/atomic_file.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/core/types.hpp>
#include <elmcal/core/version.hpp>
#include <elmcal/kinematics/comau.hpp>
#include <elmcal/kinematics/ik.hpp>
#include <elmcal/kinematics/robot_model.hpp>
#include <elmcal/elm/activation.hpp>
#include <elmcal/elm/elm.hpp>
#include <elmcal/elm/model_file.hpp>
#include <elmcal/calibration/domain.hpp>
#include <elmcal/calibration/identification.hpp>
#include <elmcal/calibration/planning.hpp>
#include <elmcal/calibration/joint_errors.hpp>
#include <elmcal/calibration/calibration.hpp>
#include <elmcal/calibration/calibrate.hpp>
#include <elmcal/compensation/compensator.hpp>
