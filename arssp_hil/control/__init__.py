"""The paper's controllers (SPEC §3): per-axis PID, CMAC-PID, SMC, SMC-CMAC; decoupling, friction
compensation (with its breakaway ramp), state estimation, and the three-axis control law that
combines them."""

from arssp_hil.control.axis import CONTROLLER_NAMES, axis_params, build_axis_controller, build_cmac
from arssp_hil.control.breakaway import BreakawayRamp
from arssp_hil.control.cmac import CMAC, LEARNING_VARIANTS
from arssp_hil.control.cmac_control import CmacControl
from arssp_hil.control.decoupler import CrossFeedbackDecoupler
from arssp_hil.control.estimator import StateEstimate, StateEstimator
from arssp_hil.control.friction import FrictionCompensator
from arssp_hil.control.law import ControlLaw, build_control_law, gimbal_dynamics_from_profile
from arssp_hil.control.nominal import AxisMeas, AxisNominal, AxisRef
from arssp_hil.control.pid import PID
from arssp_hil.control.smc import SMC

__all__ = [
    "AxisMeas", "AxisNominal", "AxisRef", "BreakawayRamp", "CMAC", "CONTROLLER_NAMES", "CmacControl",
    "ControlLaw",
    "CrossFeedbackDecoupler", "FrictionCompensator", "LEARNING_VARIANTS", "PID", "SMC",
    "StateEstimate", "StateEstimator", "axis_params", "build_axis_controller", "build_cmac",
    "build_control_law", "gimbal_dynamics_from_profile",
]
