// Joint-space inertia matrix (CRBA, armature on the diagonal), made symmetric.
#include "generator.hpp"

#include <pinocchio/algorithm/crba.hpp>

namespace forgepath
{
  std::vector<::casadi::Function> crba_functions(const Problem & p)
  {
    using casadi::Function;
    const ModelSX & model = p.model_sx_payload;
    const Symbols & s = p.sym;
    DataSX data(model);
    pinocchio::crba(model, data, s.q_e, pinocchio::Convention::WORLD);
    // CRBA fills the upper triangle only.
    MatrixSX M = data.M;
    M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
    return {Function("mass_matrix", std::vector<SX>{s.q, s.payload}, std::vector<SX>{to_casadi(M)},
                     std::vector<std::string>{"q", "payload"}, std::vector<std::string>{"M"})};
  }
} // namespace forgepath
