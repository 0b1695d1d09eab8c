// Inverse dynamics (RNEA) with the symbolic payload, and its two classic special cases.
#include "generator.hpp"

#include <pinocchio/algorithm/rnea.hpp>

namespace forgepath
{
  std::vector<::casadi::Function> rnea_functions(const Problem & p)
  {
    using casadi::Function;
    const ModelSX & model = p.model_sx_payload;
    const Symbols & s = p.sym;
    std::vector<Function> out;
    {
      DataSX data(model);
      pinocchio::rnea(model, data, s.q_e, s.v_e, s.a_e);
      out.emplace_back("rnea", std::vector<SX>{s.q, s.v, s.a, s.payload},
                       std::vector<SX>{to_casadi(data.tau)},
                       std::vector<std::string>{"q", "v", "a", "payload"},
                       std::vector<std::string>{"tau"});
    }
    {
      DataSX data(model);
      pinocchio::nonLinearEffects(model, data, s.q_e, s.v_e);
      out.emplace_back("nonlinear_effects", std::vector<SX>{s.q, s.v, s.payload},
                       std::vector<SX>{to_casadi(data.nle)},
                       std::vector<std::string>{"q", "v", "payload"},
                       std::vector<std::string>{"nle"});
    }
    {
      DataSX data(model);
      pinocchio::computeGeneralizedGravity(model, data, s.q_e);
      out.emplace_back("gravity", std::vector<SX>{s.q, s.payload},
                       std::vector<SX>{to_casadi(data.g)},
                       std::vector<std::string>{"q", "payload"},
                       std::vector<std::string>{"g"});
    }
    return out;
  }
} // namespace forgepath
