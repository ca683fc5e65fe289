"""The three-axis control law: per-axis controllers + friction compensation (with its breakaway
ramp) + decoupler, clipped.

u_i = clip(controller_i(ref_i, meas_i) + decoupler_i + friction_i + breakaway_i,
           ±axes.<axis>.voltage_limit_V)

for each controlled axis; an axis that is not controlled (a prescribed axis in paper-sim) gets 0 V,
though the decoupler still runs every period so its derivative filters stay continuous.
The controlled variable (`measure`) is the axis angle θ (`"axis"`: paper-sim, tracking) or the
frame's inertial angle (`"inertial"`: pointing), taken from the `StateEstimate`; the decoupler always
reads θ, θ', ω_b and the friction compensator the measured axis rate θ'; the breakaway ramp
(`breakaway.py`) the controlled error, the reference's rate and acceleration and θ'. The decoupler
matches the measure: the paper's joint-space one for `"axis"`, the inertial one
(`CrossFeedbackDecoupler(..., inertial=True)`) for `"inertial"`; a law given the other is refused.
When the decoupler cancels back-EMF (`controllers.decoupler.back_emf`), the SMC's nominal model is
built without back-EMF, so the two do not both cancel it.
Everything the 1 kHz step needs is looked up at construction; the step loops over plain floats.
"""

from __future__ import annotations


import numpy as np

from arssp_hil import AXES
from arssp_hil.control.axis import CONTROLLER_NAMES, axis_params, build_axis_controller
from arssp_hil.control.breakaway import BreakawayRamp
from arssp_hil.control.decoupler import CrossFeedbackDecoupler
from arssp_hil.control.friction import FrictionCompensator
from arssp_hil.control.knowledge import controller_model
from arssp_hil.control.nominal import AxisMeas, AxisNominal, AxisRef
from arssp_hil.errors import UsageError
from arssp_hil.model.dynamics import GimbalDynamics
from arssp_hil.model.friction import StribeckParams
from arssp_hil.model.motor import MotorParams
from arssp_hil.model.jit import jit_enabled
from arssp_hil.units import arcsec_to_rad

MEASURES = ("axis", "inertial")


class ControlLaw:
    """Three axes of control; `step(refs, est) -> u_V (3,)`."""

    def __init__(self, controllers, voltage_limits_V, friction=None, decoupler=None,
                 controlled=(True, True, True), measure: str = "axis", *, breakaway=None):
        if measure not in MEASURES:
            raise UsageError(f"unknown controlled variable {measure!r}; known: {', '.join(MEASURES)}")
        self.controllers = list(controllers)
        self.voltage_limits_V = tuple(float(v) for v in voltage_limits_V)
        self.friction = None if friction is None else list(friction)
        self.breakaway = None if breakaway is None else list(breakaway)
        self.decoupler = decoupler
        self.controlled = tuple(bool(c) for c in controlled)
        self.measure = measure
        if decoupler is not None and decoupler.inertial != (measure == "inertial"):
            raise UsageError(f"ControlLaw measure {measure!r}: needs the decoupler built with "
                             f"inertial={measure == 'inertial'}")
        self._active = tuple(i for i in range(3) if self.controlled[i])
        self._inertial = measure == "inertial"

    def reset(self) -> None:
        """Reset every controller, compensator and the decoupler."""
        for block in self.controllers + (self.friction or []) + (self.breakaway or []):
            block.reset()
        if self.decoupler is not None:
            self.decoupler.reset()

    def step(self, refs, est) -> np.ndarray:
        """Voltages (3,) for refs (3, 3) rows [θ, θ', θ''] per axis and a `StateEstimate`."""
        r = refs.tolist() if isinstance(refs, np.ndarray) else refs
        theta, theta_dot = est.theta.tolist(), est.theta_dot.tolist()
        if self._inertial:
            angle, rate = est.inertial_angle_rad.tolist(), est.inertial_rate_rad_s.tolist()
        else:
            angle, rate = theta, theta_dot
        u = [0.0, 0.0, 0.0]
        ctrl, active = self.controllers, self._active
        for i in active:  # tuple.__new__: the named tuples built without their Python __new__
            u[i] = ctrl[i].step(_new(AxisRef, r[i]), _new(AxisMeas, (angle[i], rate[i])))
        if self.decoupler is not None:
            ud = self.decoupler.voltages(theta, theta_dot, est.omega_b.tolist())
            for i in active:
                u[i] += ud[i]
        if self.friction is not None:
            fric = self.friction
            for i in active:
                u[i] += fric[i].step(theta_dot[i])
        if self.breakaway is not None:
            ramp = self.breakaway
            for i in active:
                ref = r[i]
                u[i] += ramp[i].step(angle[i] - ref[0], ref[1], ref[2], theta_dot[i])
        lim = self.voltage_limits_V
        for i in active:
            u[i] = min(lim[i], max(-lim[i], u[i]))
        return np.array(u)


_new = tuple.__new__


def gimbal_dynamics_from_profile(data: dict, jit: bool = False) -> GimbalDynamics:
    """The nominal rigid-body model from the controller model's `inertia_kg_m2`."""
    inertia = controller_model(data)["inertia_kg_m2"]
    return GimbalDynamics(roll=inertia["roll"], pitch=inertia["pitch"], azimuth=inertia["azimuth"],
                          jit=jit)


def build_control_law(data: dict, controller_name: str, decoupling: bool,
                      controlled=(True, True, True), measure: str = "axis") -> ControlLaw:
    """The control law of a validated profile dict: controller `controller_name` on every axis,
    friction compensation if `controllers.friction_compensation.enabled` (with its breakaway ramp if
    that block's `breakaway.enabled`), the decoupler if
    `decoupling`; every model-based part from `knowledge.controller_model(data)`, never `plant:`.
    UsageError names an unknown controller and lists the known ones."""
    if controller_name not in CONTROLLER_NAMES:
        raise UsageError(f"unknown controller {controller_name!r}; "
                         f"known controllers: {', '.join(CONTROLLER_NAMES)}")
    dt_s = float(data["sample_time_s"])
    section = data["controllers"]
    dec_cfg = section["decoupler"]
    emf_cancelled = bool(decoupling) and bool(dec_cfg["back_emf"])
    model = controller_model(data)
    motors = [MotorParams(**model["motors"][axis]) for axis in AXES]
    limits = [float(data["axes"][axis]["voltage_limit_V"]) for axis in AXES]
    controllers = []
    for axis, limit in zip(AXES, limits):
        nominal = AxisNominal.from_profile(data, axis)
        if emf_cancelled:
            nominal = nominal.without_back_emf()
        params = {**axis_params(section[controller_name], axis), "output_limit_V": limit}
        controllers.append(build_axis_controller(controller_name, params, nominal, dt_s))
    friction = breakaway = None
    fc_cfg = section["friction_compensation"]
    stribeck = [StribeckParams(**model["friction"][axis]) for axis in AXES]
    if fc_cfg["enabled"]:
        friction = [FrictionCompensator(params, motor, fc_cfg["smooth_rate_rad_s"])
                    for params, motor in zip(stribeck, motors)]
        ramp_cfg = fc_cfg.get("breakaway") or {}
        if ramp_cfg.get("enabled"):
            breakaway = [BreakawayRamp(params, motor, dt_s, arcsec_to_rad(ramp_cfg["error_arcsec"]),
                                       ramp_cfg["ramp_breakaways_per_s"], ramp_cfg["rest_rate_rad_s"],
                                       ramp_cfg["wait_s"])
                         for params, motor in zip(stribeck, motors)]
    decoupler = None
    if decoupling:
        nominal_dynamics = gimbal_dynamics_from_profile(data, jit=jit_enabled())  # compiled: #10
        decoupler = CrossFeedbackDecoupler(nominal_dynamics, motors, dt_s,
                                           dec_cfg["derivative_filter_hz"], dec_cfg["back_emf"],
                                           inertial=measure == "inertial")
    return ControlLaw(controllers, limits, friction, decoupler, controlled, measure,
                      breakaway=breakaway)
