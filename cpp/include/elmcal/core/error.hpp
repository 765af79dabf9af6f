#pragma once
//! \file error.hpp
//! One exception family for set-up and bad input. Real-time paths never throw;
//! they return a status instead (see ik.hpp).

#include <stdexcept>
#include <string>

namespace elmcal {

//! Base of every exception elmcal throws.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

//! A URDF file or string that cannot be read or used (missing file, bad XML,
//! no chain between the links, unsupported joint, ...).
class UrdfError : public Error {
 public:
  using Error::Error;
};

//! Arguments of the wrong shape or with non-finite values.
class InputError : public Error {
 public:
  using Error::Error;
};

//! A robot that is not of the shape a solver needs (e.g. not ortho-parallel
//! with a spherical wrist for the analytic IK).
class KinematicsError : public Error {
 public:
  using Error::Error;
};

}  // namespace elmcal
