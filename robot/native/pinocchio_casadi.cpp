// Pinocchio's own templated algorithms evaluated on casadi::SX (Pinocchio's CasADi backend),
// saved as named casadi Functions that Python loads with casadi.Function.load.
//
// The pip wheel `pin` has no `pinocchio.casadi` module, so this small extension is the bridge:
// it parses a URDF with Pinocchio's C++ parser, casts the model to SX and records RNEA, CRBA,
// ABA, kinematics, frame Jacobians and the centre of mass as expression graphs.

#include <casadi/config.h>
#include <pinocchio/autodiff/casadi.hpp>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <stdexcept>
#include <string>
#include <vector>

namespace py = pybind11;

using SX = casadi::SX;
using ADModel = pinocchio::ModelTpl<SX>;
using ADData = pinocchio::DataTpl<SX>;
using ADVector = Eigen::Matrix<SX, Eigen::Dynamic, 1>;

namespace
{

  SX to_casadi(const Eigen::MatrixBase<Eigen::Matrix<SX, Eigen::Dynamic, Eigen::Dynamic>> & m)
  {
    SX out(m.rows(), m.cols());
    pinocchio::casadi::copy(m, out);
    return out;
  }

  template<typename Derived>
  SX to_casadi_any(const Eigen::MatrixBase<Derived> & m)
  {
    Eigen::Matrix<SX, Eigen::Dynamic, Eigen::Dynamic> dense = m;
    return to_casadi(dense);
  }

  ADVector to_eigen(const SX & v)
  {
    ADVector out(v.size1());
    pinocchio::casadi::copy(v, out);
    return out;
  }

  void save(
    const std::string & directory,
    const std::string & name,
    const std::vector<SX> & inputs,
    const std::vector<SX> & outputs,
    const std::vector<std::string> & input_names,
    const std::vector<std::string> & output_names)
  {
    casadi::Function f(name, inputs, outputs, input_names, output_names);
    f.save(directory + "/" + name + ".casadi");
  }

  // Writes one <name>.casadi file per Function into `directory`.
  // `frames` name the points whose kinematics are exported, in order. Positions, velocities and
  // Jacobians are 3-D and world-aligned: Python picks the rows of the plane of motion.
  void generate(
    const std::string & urdf_xml,
    const std::vector<std::string> & frames,
    const std::vector<double> & gravity,
    const std::string & directory)
  {
    if (gravity.size() != 3)
      throw std::invalid_argument("gravity must have 3 components");

    pinocchio::Model model;
    pinocchio::urdf::buildModelFromXML(urdf_xml, model);
    model.gravity.linear(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]));
    if (model.nq != model.nv)
      throw std::invalid_argument("only models with nq == nv (revolute or prismatic joints) are supported");

    std::vector<pinocchio::FrameIndex> frame_ids;
    for (const auto & name : frames)
    {
      if (!model.existFrame(name))
        throw std::invalid_argument("the URDF has no frame named '" + name + "'");
      frame_ids.push_back(model.getFrameId(name));
    }

    const ADModel ad_model = model.cast<SX>();
    ADData data(ad_model);
    const int n = model.nv;
    const SX q = SX::sym("q", n), v = SX::sym("v", n), a = SX::sym("a", n), tau = SX::sym("tau", n);
    const ADVector q_e = to_eigen(q), v_e = to_eigen(v), a_e = to_eigen(a), tau_e = to_eigen(tau);

    pinocchio::rnea(ad_model, data, q_e, v_e, a_e);
    save(directory, "inverse_dynamics", {q, v, a}, {to_casadi_any(data.tau)}, {"q", "v", "a"}, {"tau"});

    pinocchio::nonLinearEffects(ad_model, data, q_e, v_e);
    save(directory, "bias", {q, v}, {to_casadi_any(data.nle)}, {"q", "v"}, {"h"});

    pinocchio::computeGeneralizedGravity(ad_model, data, q_e);
    save(directory, "gravity", {q}, {to_casadi_any(data.g)}, {"q"}, {"g"});

    pinocchio::crba(ad_model, data, q_e);
    // CRBA fills the upper triangle only.
    data.M.triangularView<Eigen::StrictlyLower>() =
      data.M.transpose().triangularView<Eigen::StrictlyLower>();
    save(directory, "mass_matrix", {q}, {to_casadi_any(data.M)}, {"q"}, {"M"});

    pinocchio::computeCoriolisMatrix(ad_model, data, q_e, v_e);
    save(directory, "coriolis_matrix", {q, v}, {to_casadi_any(data.C)}, {"q", "v"}, {"C"});

    pinocchio::aba(ad_model, data, q_e, v_e, tau_e);
    save(directory, "forward_dynamics", {q, v, tau}, {to_casadi_any(data.ddq)}, {"q", "v", "tau"}, {"a"});

    const int k = static_cast<int>(frame_ids.size());
    pinocchio::forwardKinematics(ad_model, data, q_e, v_e);
    pinocchio::updateFramePlacements(ad_model, data);
    Eigen::Matrix<SX, Eigen::Dynamic, Eigen::Dynamic> points(3, k), velocities(3, k);
    for (int j = 0; j < k; ++j)
    {
      points.col(j) = data.oMf[frame_ids[j]].translation();
      velocities.col(j) =
        pinocchio::getFrameVelocity(ad_model, data, frame_ids[j], pinocchio::LOCAL_WORLD_ALIGNED)
          .linear();
    }
    save(directory, "points", {q}, {to_casadi_any(points)}, {"q"}, {"p"});
    save(directory, "point_velocities", {q, v}, {to_casadi_any(velocities)}, {"q", "v"}, {"pdot"});

    pinocchio::computeJointJacobians(ad_model, data, q_e);
    pinocchio::updateFramePlacements(ad_model, data);
    for (int j = 0; j < k; ++j)
    {
      Eigen::Matrix<SX, 6, Eigen::Dynamic> J(6, n);
      J.setZero();
      pinocchio::getFrameJacobian(ad_model, data, frame_ids[j], pinocchio::LOCAL_WORLD_ALIGNED, J);
      save(
        directory, "point_jacobian_" + std::to_string(j), {q}, {to_casadi_any(J.topRows<3>())}, {"q"},
        {"J"});
    }

    pinocchio::centerOfMass(ad_model, data, q_e, false);
    save(directory, "com", {q}, {to_casadi_any(data.com[0])}, {"q"}, {"c"});

    pinocchio::centerOfMass(ad_model, data, q_e, v_e, a_e, false);
    save(
      directory, "com_acceleration", {q, v, a}, {to_casadi_any(data.acom[0])},
      {"q", "v", "a"}, {"c_ddot"});
  }

} // namespace

PYBIND11_MODULE(_pinocchio_casadi, m)
{
  m.doc() = "Pinocchio's algorithms on casadi::SX, saved as casadi Functions.";
  m.attr("casadi_version") = CASADI_VERSION_STRING;
  m.attr("pinocchio_version") = PINOCCHIO_VERSION;
  m.def(
    "generate", &generate, py::arg("urdf_xml"), py::arg("frames"), py::arg("gravity"),
    py::arg("directory"),
    "Parse `urdf_xml`, build the dynamics on casadi.SX and save one <name>.casadi file per "
    "Function into `directory`.");
}
