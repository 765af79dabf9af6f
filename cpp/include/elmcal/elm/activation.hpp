#pragma once
//! \file activation.hpp
//! The hidden-neuron activations of an ELM (a header of its own: the SIMD kernels need it, and
//! nothing else of the ELM).

#include <string>

namespace elmcal {

//! Hidden-neuron activation.
enum class Activation {
  Sigmoid,   //!< 1 / (1 + exp(-a))     ("sig", the thesis's)
  Sine,      //!< sin(a)                ("sin")
  HardLimit, //!< a >= 0 ? 1 : 0        ("hardlim")
  Tanh,      //!< tanh(a)               ("tanh")
  Gaussian,  //!< exp(-a^2)             ("rbf")
};

const char* to_string(Activation a) noexcept;
//! "sig", "sin", "hardlim", "tanh", "rbf". \throws InputError naming the known ones.
Activation parse_activation(const std::string& s);

}  // namespace elmcal
