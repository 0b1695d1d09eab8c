// Forward dynamics (ABA) with the symbolic payload.
#include "generator.hpp"

#include <pinocchio/algorithm/aba.hpp>

namespace forgepath
{
  std::vector<::casadi::Function> aba_functions(const Problem & p)
  {
    using casadi::Function;
    const ModelSX & model = p.model_sx_payload;
    const Symbols & s = p.sym;
    DataSX data(model);
    pinocchio::aba(model, data, s.q_e, s.v_e, s.tau_e, pinocchio::Convention::WORLD);
    return {Function("aba", std::vector<SX>{s.q, s.v, s.tau, s.payload},
                     std::vector<SX>{to_casadi(data.ddq)},
                     std::vector<std::string>{"q", "v", "tau", "payload"},
                     std::vector<std::string>{"a"})};
  }
} // namespace forgepath
