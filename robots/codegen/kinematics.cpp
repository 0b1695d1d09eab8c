// Tool-frame kinematics: pose, Jacobian, Jdot*v and the roll-pitch-yaw rate map of eq. 5.
#include "generator.hpp"

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/math.hpp>

namespace forgepath
{
  std::vector<::casadi::Function> kinematics_functions(const Problem & p)
  {
    using casadi::Function;
    const ModelSX & model = p.model_sx;
    const Symbols & s = p.sym;
    const auto frame = p.tool_frame;
    std::vector<Function> out;

    {
      DataSX data(model);
      pinocchio::framesForwardKinematics(model, data, s.q_e);
      const MatrixSX T = data.oMf[frame].toHomogeneousMatrix();
      out.emplace_back("fk", std::vector<SX>{s.q}, std::vector<SX>{to_casadi(T)},
                       std::vector<std::string>{"q"}, std::vector<std::string>{"pose"});

      // Roll-pitch-yaw of the tool, R = Rz(yaw) Ry(pitch) Rx(roll) as pinocchio::rpy. The
      // closed form is written out because matrixToRpy branches on values, which SX cannot.
      const auto & R = data.oMf[frame].rotation();
      Eigen::Matrix<SX, 3, 1> rpy;
      rpy[0] = atan2(R(2, 1), R(2, 2));
      rpy[1] = atan2(-R(2, 0), sqrt(R(2, 1) * R(2, 1) + R(2, 2) * R(2, 2)));
      rpy[2] = atan2(R(1, 0), R(0, 0));
      const MatrixSX Tr = pinocchio::rpy::computeRpyJacobianInverse(rpy, pinocchio::WORLD);
      out.emplace_back("rpy_rate_map", std::vector<SX>{s.q}, std::vector<SX>{to_casadi(Tr)},
                       std::vector<std::string>{"q"}, std::vector<std::string>{"T"});
      out.emplace_back("tool_rpy", std::vector<SX>{s.q}, std::vector<SX>{to_casadi(rpy)},
                       std::vector<std::string>{"q"}, std::vector<std::string>{"rpy"});
    }
    {
      DataSX data(model);
      MatrixSX J = MatrixSX::Zero(6, model.nv);
      pinocchio::computeFrameJacobian(model, data, s.q_e, frame, pinocchio::LOCAL_WORLD_ALIGNED, J);
      out.emplace_back("jacobian", std::vector<SX>{s.q}, std::vector<SX>{to_casadi(J)},
                       std::vector<std::string>{"q"}, std::vector<std::string>{"J"});
    }
    {
      // d/dt(J) v: the tool's classical acceleration when the joints do not accelerate.
      DataSX data(model);
      const VectorSX zero = VectorSX::Zero(model.nv);
      pinocchio::forwardKinematics(model, data, s.q_e, s.v_e, zero);
      pinocchio::updateFramePlacements(model, data);
      const auto acc = pinocchio::getFrameClassicalAcceleration(
        model, data, frame, pinocchio::LOCAL_WORLD_ALIGNED);
      const VectorSX jdv = acc.toVector();
      out.emplace_back("jacobian_dot_v", std::vector<SX>{s.q, s.v}, std::vector<SX>{to_casadi(jdv)},
                       std::vector<std::string>{"q", "v"}, std::vector<std::string>{"Jdot_v"});
    }
    return out;
  }
} // namespace forgepath
