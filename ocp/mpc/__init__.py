"""The closed loop: a plan re-solved from the simulated state every control period.

:mod:`ocp.mpc.replan` holds the receding-horizon controller (Ipopt re-solves or the real-time
iteration) and the closed-loop run; :mod:`ocp.mpc.rti` the real-time iteration's SQP step and
:mod:`ocp.mpc.stagewise` its stage-wise QP for HPIPM.
"""

from ocp.mpc.replan import (FALLBACKS, MIN_INTERVALS, MODES, SETTLE, OpenLoop, Replanner, closed_loop, shift,
                            summary, window)
from ocp.mpc.rti import (DAMPING, HESSIANS, QPSOL, QPSOL_OPTIONS, CostCurvature, RealTimeIteration,
                         rti_qpsol)

__all__ = ["DAMPING", "FALLBACKS", "HESSIANS", "MIN_INTERVALS", "MODES", "QPSOL", "QPSOL_OPTIONS", "SETTLE",
           "CostCurvature", "OpenLoop", "RealTimeIteration", "Replanner", "closed_loop", "rti_qpsol", "shift", "summary",
           "window"]
