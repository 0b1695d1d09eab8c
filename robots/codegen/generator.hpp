// forgepath dynamics generator: Pinocchio's own algorithms instantiated on casadi::SX.
//
// The generator reads a plain-text description of a Pinocchio model (written by
// forgepath.robots.codegen from the robot's pinocchio.Model), rebuilds the model with
// Pinocchio's API, casts it to casadi::SX and saves one serialized casadi::Function per
// quantity. Each algorithm lives in its own translation unit so that the (slow, memory
// hungry) template instantiation can run on several cores.
#pragma once

#include <pinocchio/autodiff/casadi.hpp>
#include <pinocchio/multibody.hpp>

#include <string>
#include <vector>

namespace forgepath
{
  using SX = ::casadi::SX;
  using Model = pinocchio::Model;
  using ModelSX = pinocchio::ModelTpl<SX>;
  using DataSX = pinocchio::DataTpl<SX>;
  using VectorSX = Eigen::Matrix<SX, Eigen::Dynamic, 1>;
  using MatrixSX = Eigen::Matrix<SX, Eigen::Dynamic, Eigen::Dynamic>;

  // Symbols shared by every function; names are the casadi.Function input names.
  struct Symbols
  {
    SX q, v, a, tau, payload;
    VectorSX q_e, v_e, a_e, tau_e, payload_e;
  };

  struct Problem
  {
    Model model;                       // numeric model as read from the text file
    ModelSX model_sx;                  // the same model on casadi::SX, without payload
    ModelSX model_sx_payload;          // with the symbolic payload added at the tool frame
    pinocchio::FrameIndex tool_frame;  // index of the tool frame in both models
    Symbols sym;
  };

  SX to_casadi(const MatrixSX & m);
  VectorSX to_eigen(const SX & m);

  // One function per translation unit; each returns the functions it builds.
  std::vector<::casadi::Function> kinematics_functions(const Problem & p);
  std::vector<::casadi::Function> rnea_functions(const Problem & p);
  std::vector<::casadi::Function> crba_functions(const Problem & p);
  std::vector<::casadi::Function> aba_functions(const Problem & p);
  std::vector<::casadi::Function> regressor_functions(const Problem & p);
} // namespace forgepath
