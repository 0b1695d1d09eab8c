// Entry point of the generator: parse the model text, build the SX problem, save functions.
//
// usage: forgepath-dyngen MODEL_TXT OUTPUT_DIR
//
// MODEL_TXT (written by forgepath.robots.codegen.write_model_text):
//   forgepath-model 1
//   gravity gx gy gz
//   joint NAME TYPE [ax ay az] PARENT px py pz R00 R01 R02 R10 R11 R12 R20 R21 R22
//         MASS cx cy cz Ixx Ixy Iyy Ixz Iyz Izz ARMATURE
//   tool NAME PARENT px py pz R00 ... R22
// TYPE is RX, RY, RZ, RU (revolute, unaligned axis), PX, PY, PZ or PU; the inertia is
// about the centre of mass, in the joint frame.
#include "generator.hpp"

#include <pinocchio/algorithm/model.hpp>

#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>

namespace forgepath
{
  // Defined in regressor.cpp (declared here to keep generator.hpp, and so every unit, unchanged).
  Eigen::Matrix<double, 10, 10> parameter_transform(const pinocchio::SE3 & placement);

  SX to_casadi(const MatrixSX & m)
  {
    SX out(m.rows(), m.cols());
    pinocchio::casadi::copy(m, out);
    return out;
  }

  VectorSX to_eigen(const SX & m)
  {
    VectorSX out(m.size1());
    for (casadi_int i = 0; i < m.size1(); ++i)
      out[i] = m(i);
    return out;
  }
} // namespace forgepath

namespace
{
  using namespace forgepath;

  pinocchio::SE3 read_placement(std::istream & in)
  {
    Eigen::Vector3d p;
    Eigen::Matrix3d R;
    in >> p[0] >> p[1] >> p[2];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        in >> R(i, j);
    return pinocchio::SE3(R, p);
  }

  pinocchio::JointModel read_joint_model(const std::string & type, std::istream & in)
  {
    if (type == "RX")
      return pinocchio::JointModelRX();
    if (type == "RY")
      return pinocchio::JointModelRY();
    if (type == "RZ")
      return pinocchio::JointModelRZ();
    if (type == "PX")
      return pinocchio::JointModelPX();
    if (type == "PY")
      return pinocchio::JointModelPY();
    if (type == "PZ")
      return pinocchio::JointModelPZ();
    Eigen::Vector3d axis;
    in >> axis[0] >> axis[1] >> axis[2];
    if (type == "RU")
      return pinocchio::JointModelRevoluteUnaligned(axis);
    if (type == "PU")
      return pinocchio::JointModelPrismaticUnaligned(axis);
    throw std::runtime_error("unsupported joint type '" + type + "'");
  }

  Problem read_problem(const std::string & path)
  {
    std::ifstream file(path);
    if (!file)
      throw std::runtime_error("cannot open " + path);
    Problem p;
    std::vector<double> armature;
    std::string line, tag;
    bool have_tool = false;
    while (std::getline(file, line))
    {
      std::istringstream in(line);
      if (!(in >> tag))
        continue;
      if (tag == "forgepath-model")
        continue;
      if (tag == "gravity")
      {
        Eigen::Vector3d g;
        in >> g[0] >> g[1] >> g[2];
        p.model.gravity.linear(g);
      }
      else if (tag == "joint")
      {
        std::string name, type;
        int parent;
        in >> name >> type;
        pinocchio::JointModel jmodel = read_joint_model(type, in);
        in >> parent;
        pinocchio::SE3 placement = read_placement(in);
        double mass, arm;
        Eigen::Vector3d com;
        double I[6];
        in >> mass >> com[0] >> com[1] >> com[2];
        for (double & x : I)
          in >> x;
        in >> arm;
        if (!in)
          throw std::runtime_error("malformed joint line: " + line);
        const pinocchio::JointIndex id =
          p.model.addJoint(static_cast<pinocchio::JointIndex>(parent), jmodel, placement, name);
        // Assigned, not appended: the text already holds the joint's merged inertia exactly.
        p.model.inertias[id] =
          pinocchio::Inertia(mass, com, pinocchio::Symmetric3(I[0], I[1], I[2], I[3], I[4], I[5]));
        p.model.addJointFrame(id);
        armature.push_back(arm);
      }
      else if (tag == "tool")
      {
        std::string name;
        int parent;
        in >> name >> parent;
        pinocchio::SE3 placement = read_placement(in);
        if (!in)
          throw std::runtime_error("malformed tool line: " + line);
        const auto parent_frame = p.model.getFrameId(p.model.names[parent], pinocchio::JOINT);
        p.tool_frame = p.model.addFrame(pinocchio::Frame(
          name, static_cast<pinocchio::JointIndex>(parent), parent_frame, placement,
          pinocchio::OP_FRAME));
        have_tool = true;
      }
      else
        throw std::runtime_error("unknown line tag '" + tag + "'");
    }
    if (!have_tool)
      throw std::runtime_error("model text has no tool line");
    for (std::size_t i = 0; i < armature.size(); ++i)
      p.model.armature[static_cast<Eigen::Index>(i)] = armature[i];

    p.model_sx = p.model.cast<SX>();

    const int nv = p.model.nv;
    Symbols & s = p.sym;
    s.q = SX::sym("q", p.model.nq);
    s.v = SX::sym("v", nv);
    s.a = SX::sym("a", nv);
    s.tau = SX::sym("tau", nv);
    s.payload = SX::sym("payload", 10);
    s.q_e = to_eigen(s.q);
    s.v_e = to_eigen(s.v);
    s.a_e = to_eigen(s.a);
    s.tau_e = to_eigen(s.tau);
    s.payload_e = to_eigen(s.payload);

    // The payload is a rigid body fixed to the tool frame: its inertia, given in the tool frame
    // as Pinocchio dynamic parameters, is moved to the parent joint's frame and added there.
    // The sum is taken on dynamic parameters, which are linear, so the only division left is
    // by the total mass (link + payload): a zero payload stays exact instead of 0/0.
    p.model_sx_payload = p.model_sx;
    const auto & frame = p.model.frames[p.tool_frame];
    const pinocchio::JointIndex parent = frame.parentJoint;
    if (!(p.model.inertias[parent].mass() > 0))
      throw std::runtime_error("the tool's parent link has no mass; a payload cannot be added to it");
    const Eigen::Matrix<SX, 10, 1> link = p.model_sx.inertias[parent].toDynamicParameters();
    const Eigen::Matrix<SX, 10, 10> A = parameter_transform(frame.placement).cast<SX>();
    const Eigen::Matrix<SX, 10, 1> pi = s.payload_e;
    const Eigen::Matrix<SX, 10, 1> total = link + A * pi;
    p.model_sx_payload.inertias[parent] = pinocchio::InertiaTpl<SX>::FromDynamicParameters(total);
    return p;
  }
} // namespace

int main(int argc, char ** argv)
{
  if (argc != 3)
  {
    std::cerr << "usage: " << argv[0] << " MODEL_TXT OUTPUT_DIR\n";
    return 2;
  }
  try
  {
    const Problem p = read_problem(argv[1]);
    const std::string out = argv[2];
    using Builder = std::vector<::casadi::Function> (*)(const Problem &);
    const Builder builders[] = {
      kinematics_functions, rnea_functions, crba_functions, aba_functions, regressor_functions};
    for (Builder build : builders)
      for (const ::casadi::Function & f : build(p))
      {
        f.save(out + "/" + f.name() + ".casadi");
        std::cout << f.name() << std::endl;
      }
  }
  catch (const std::exception & e)
  {
    std::cerr << "forgepath-dyngen: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
