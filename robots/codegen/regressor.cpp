// Payload regressor: tau = rnea(q, v, a, 0) + Y(q, v, a) * payload.
//
// Pinocchio's joint torque regressor gives, per joint, the columns for that joint's dynamic
// parameters expressed in the joint frame. The payload's parameters are expressed in the
// tool frame; dynamic parameters transform linearly under a change of frame, so the payload
// columns are the parent joint's columns times that 10x10 linear map.
#include "generator.hpp"

#include <pinocchio/algorithm/regressor.hpp>

namespace forgepath
{
  // The 10x10 matrix A with pi_joint = A * pi_tool for a body fixed at `placement`.
    // The map is linear, so it is read off column by column from differences around a
    // physically valid body (unit point mass), which keeps Inertia's mass division finite.
  Eigen::Matrix<double, 10, 10> parameter_transform(const pinocchio::SE3 & placement)
  {
      using Params = Eigen::Matrix<double, 10, 1>;
      auto moved = [&](const Params & pi) {
        return placement.act(pinocchio::Inertia::FromDynamicParameters(pi)).toDynamicParameters();
      };
      const Params base = pinocchio::Inertia(1.0, Eigen::Vector3d::Zero(), pinocchio::Symmetric3::Identity())
                            .toDynamicParameters();
      const Params moved_base = moved(base);
      Eigen::Matrix<double, 10, 10> A;
      for (int k = 0; k < 10; ++k)
      {
        Params pi = base;
        pi[k] += 1.0;
        A.col(k) = moved(pi) - moved_base;
      }
      return A;
  }

  std::vector<::casadi::Function> regressor_functions(const Problem & p)
  {
    using casadi::Function;
    const ModelSX & model = p.model_sx;
    const Symbols & s = p.sym;
    DataSX data(model);
    pinocchio::computeJointTorqueRegressor(model, data, s.q_e, s.v_e, s.a_e);
    const auto & frame = p.model.frames[p.tool_frame];
    const Eigen::Index first = 10 * (static_cast<Eigen::Index>(frame.parentJoint) - 1);
    const MatrixSX Y_joint = data.jointTorqueRegressor.middleCols(first, 10);
    const MatrixSX A = parameter_transform(frame.placement).cast<SX>();
    const MatrixSX Y = Y_joint * A;
    return {Function("payload_regressor", std::vector<SX>{s.q, s.v, s.a},
                     std::vector<SX>{to_casadi(Y)}, std::vector<std::string>{"q", "v", "a"},
                     std::vector<std::string>{"Y"})};
  }
} // namespace forgepath
