"""How far a plan is from the dynamics it was planned with: the fidelity check and the simulator.

``check`` (:mod:`ocp.fidelity.check`) re-integrates every interval of a Result with CVODES;
:mod:`ocp.fidelity.simulate` runs the same ODE (:mod:`ocp.fidelity.integrator`) under any
controller, with pushes, into a Result.
"""

from ocp.fidelity.check import DRIFT_THRESHOLD, check, radau_errors, result_model, summary
from ocp.fidelity.integrator import MAX_NUM_STEPS, simulator

__all__ = ["DRIFT_THRESHOLD", "MAX_NUM_STEPS", "check", "radau_errors", "result_model", "simulator", "summary"]
