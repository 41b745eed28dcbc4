"""The reference cases of every FMU: what each one pins, and where its numbers come from.

A plant case drives the plant open-loop with an input profile; its
reference is the plant's ODE (thesis 2.1, 3.1, 4.1) written out again in
:mod:`.generate` and solved in closed form or with scipy's ``solve_ivp``
under the same held inputs. A controller case replays the plant states of a
closed-loop scenario run (the scenario's controller parameters, our master
in Jacobi mode, where the controller reads the plant at the start of each
step, as it reads an input table); its reference is the commands and
diagnostics the controller produced in that run. The singular cases start
where a policy of ``controllers/policy.py`` must act (a command limit, the
steering limit, the centre of curvature, zero speed), and their generation
checks that it did.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from ..fmus import registry

__all__ = ["PlantCase", "ControllerCase", "CASES", "cases_of"]

REL_TOL = 1e-6
"""Default band half-width, a fraction of each output's range: native and rebuilt
FMUs agree with ours to 1e-12 and better, a gain changed by a percent leaves it."""

ABS_TOL = 1e-12
"""The band's least half-width: the rounding of quantities of order one, for outputs
whose whole range is rounding (the trailer's exact decoupling determinant, which
vanishes identically)."""

Profile = Callable[[np.ndarray], Mapping[str, np.ndarray]]
Pin = Callable[[Mapping[str, np.ndarray]], bool]


@dataclass(frozen=True)
class PlantCase:
    """A plant driven open-loop.

    Attributes
    ----------
    model, name : str
        Plant model and case name.
    about : str
        What the case pins (its ReadMe's first line).
    start_values : mapping
        The plant's parameters.
    inputs : callable
        ``t -> {"v": ..., "omega": ...}``, sampled at the communication points
        (the plant holds each sample over its step).
    stop_time, step_size : float
    reference : {"closed form", "solve_ivp"}
        How :mod:`.generate` computes the states.
    """

    model: str
    name: str
    about: str
    start_values: Mapping[str, float]
    inputs: Profile
    stop_time: float
    step_size: float
    reference: str
    rel_tol: float = REL_TOL
    abs_tol: float = ABS_TOL


@dataclass(frozen=True)
class ControllerCase:
    """A controller replaying the plant states of a closed-loop run.

    Attributes
    ----------
    model, name : str
        Controller model and case name.
    about : str
        What the case pins.
    scenario : str
        The scenario recorded.
    overrides : mapping
        ``--set`` values of the recorded run (``component.variable`` -> text).
    stop_time, step_size : float
    pinned : callable, optional
        ``columns -> bool`` on the recorded run (``plant.*``, ``controller.*``):
        whether the behaviour the case is for did occur.
    """

    model: str
    name: str
    about: str
    scenario: str
    overrides: Mapping[str, str] = field(default_factory=dict)
    stop_time: float = 4.0
    step_size: float = 0.01
    pinned: Pin | None = None
    rel_tol: float = REL_TOL
    abs_tol: float = ABS_TOL


def _step(t: np.ndarray) -> np.ndarray:
    return (t >= 0).astype(float)


def _reaches(name: str, bound: float) -> Pin:
    return lambda c: bool(np.max(np.abs(c[name])) >= bound * (1 - 1e-9))


def _falls_to(name: str, bound: float) -> Pin:
    return lambda c: bool(np.min(c[name]) <= bound)


def _starts_at(name: str, value: float) -> Pin:
    return lambda c: bool(c[name][0] == value)


def _both(*pins: Pin) -> Pin:
    return lambda c: all(pin(c) for pin in pins)


OMEGA_MAX, PHI_MAX, SINGULAR = 10.0, 1.2, 0.05
"""The laws' default limits (``omega_max``, ``phi_max``, ``margin_warn`` and
``tube_min``), which the singular cases must reach."""

_CENTRE = {"plant.x0": "0", "plant.y0": "0"}
"""The centre of the unit circle, and of the osculating circle of cos x at its crest."""

_NEAR_CENTRE = 0.02
"""How far from the centre the dynamic laws' cases start: at the centre itself every
point of the circle is closest, so the reported ``eta1`` there is whichever the search
finds (a native and a Python FMU find points 1e-3 apart) and no reference can pin it.
At 2 cm the closest point is unique and ``tube_margin`` = 0.02, below ``tube_min``."""

CASES: tuple[PlantCase | ControllerCase, ...] = (
    # -- plants ---------------------------------------------------------------
    PlantCase("Unicycle", "arc", "constant speed and turn rate: a circle of radius 2",
              {"x0": 0.5, "y0": -0.2, "theta0": 0.3},
              lambda t: {"v": np.full_like(t, 1.0), "omega": np.full_like(t, 0.5)},
              4.0, 0.01, "closed form"),
    PlantCase("Unicycle", "profile", "varying speed, reversing, and turn rate through zero",
              {"x0": 0.0, "y0": 0.0, "theta0": -1.0},
              lambda t: {"v": 0.2 + 0.6 * np.sin(0.8 * t), "omega": 1.5 * np.cos(0.9 * t) - 0.3},
              6.0, 0.02, "solve_ivp"),
    PlantCase("Car", "circle", "a fixed steering angle: the circle of radius l / tan(phi)",
              {"x0": 0.0, "y0": 0.0, "theta0": 0.0, "phi0": 0.4, "wheelbase": 1.0},
              lambda t: {"v": np.full_like(t, 1.0), "omega": np.zeros_like(t)},
              4.0, 0.01, "closed form"),
    PlantCase("Car", "profile", "steering back and forth, reversing at t = 3, wheelbase 1.7",
              {"x0": 1.0, "y0": -1.0, "theta0": 0.5, "phi0": -0.2, "wheelbase": 1.7},
              lambda t: {"v": 1.0 + 0.5 * np.sin(t) - 1.8 * _step(t - 3.0),
                         "omega": 0.8 * np.cos(1.7 * t)},
              6.0, 0.02, "solve_ivp"),
    PlantCase("Trailer", "straight", "the car drives straight; the trailer's angle decays "
              "as tan(x5 / 2) = tan(x5(0) / 2) exp(-v t / d1)",
              {"x0": 0.0, "y0": 0.0, "theta0": 0.0, "phi0": 0.0, "theta_trailer0": 0.8,
               "wheelbase": 1.0, "hitch_length": 0.5},
              lambda t: {"v": np.full_like(t, 1.0), "omega": np.zeros_like(t)},
              4.0, 0.01, "closed form"),
    PlantCase("Trailer", "profile", "steering while driving forward, then backing the trailer",
              {"x0": 0.0, "y0": 0.5, "theta0": 0.2, "phi0": 0.1, "theta_trailer0": 0.0,
               "wheelbase": 0.8, "hitch_length": 1.2},
              lambda t: {"v": 0.6 * np.cos(0.5 * t), "omega": 0.4 * np.sin(1.1 * t)},
              6.0, 0.02, "solve_ivp"),
    # -- controllers ----------------------------------------------------------
    ControllerCase("UnicycleTFL", "sine", "the scenario's approach to y = sin x, average hold",
                   "unicycle_tfl_sine"),
    ControllerCase("UnicycleTFL", "saturation", "a start 2 m off, heading across the path: "
                   "omega held at omega_max",
                   "unicycle_tfl_sine", {"plant.y0": "3", "plant.theta0": "1.5"},
                   pinned=_reaches("controller.omega", OMEGA_MAX)),
    ControllerCase("UnicycleTFL", "centre", "a start at the centre of the unit circle, where "
                   "the gradient of the level set vanishes (margin 0)",
                   "unicycle_tfl_circle", _CENTRE,
                   pinned=_falls_to("controller.margin", 0.0)),
    ControllerCase("CarTFL", "sine", "the scenario's approach to y = cos x, average hold",
                   "car_tfl_sine"),
    ControllerCase("CarTFL", "steering_limit", "a start 1.5 m off, heading across the "
                   "path: the steering angle held below phi_max",
                   "car_tfl_sine", {"plant.y0": "2.5", "plant.theta0": "1.2"},
                   pinned=_both(_reaches("plant.phi", PHI_MAX),
                                _reaches("controller.omega", OMEGA_MAX))),
    ControllerCase("CarTFL", "centre", "a start at the centre of the unit circle (margin 0)",
                   "car_tfl_circle", _CENTRE, pinned=_falls_to("controller.margin", 0.0)),
    ControllerCase("UnicycleDTFL", "circle", "the scenario's approach to the circle with "
                   "speed -0.5", "unicycle_dtfl_circle"),
    ControllerCase("UnicycleDTFL", "centre", "a start 2 cm from the centre of the circle at "
                   "zero speed, outside the tube: driving out straight, then u1 limited",
                   "unicycle_dtfl_circle", {"plant.x0": f"{_NEAR_CENTRE}", "plant.y0": "0",
                                            "controller.zeta1_0": "-1"},
                   pinned=_both(_falls_to("controller.tube_margin", SINGULAR),
                                _starts_at("controller.v", 0.0))),
    ControllerCase("CarDTFL", "sine", "the scenario's approach to y = cos x at 1 m/s, "
                   "average hold", "car_dtfl_sine"),
    ControllerCase("CarDTFL", "pathspeed", "a speed profile along the path at 2 m/s, "
                   "designed poles", "car_dtfl_sine_pathspeed"),
    ControllerCase("CarDTFL", "centre", "a start 2 cm from the centre of curvature of the "
                   "crest: the tube, the damped inverse, u1 and the steering limit all act",
                   "car_dtfl_sine", {"plant.x0": "0", "plant.y0": f"{_NEAR_CENTRE}"},
                   pinned=_both(_falls_to("controller.tube_margin", SINGULAR),
                                _falls_to("controller.margin", SINGULAR),
                                _reaches("plant.phi", PHI_MAX))),
    ControllerCase("TrailerATFL", "circle", "the scenario's approach to the unit circle",
                   "trailer_atfl_circle"),
    ControllerCase("TrailerATFL", "switching", "the switching law from x02 (thesis 4.3.1)",
                   "trailer_atfl_circle", {"controller.mode": "switching",
                                           "plant.x0": "1.2"}),
    ControllerCase("TrailerADTFL", "circle", "the scenario's backing onto the unit circle",
                   "trailer_adtfl_circle"),
    ControllerCase("TrailerADTFL", "sine", "the trailer onto y = cos x, average hold",
                   "trailer_adtfl_sine"),
    ControllerCase("UnicycleTracking", "circle", "the scenario's tracking of the unit circle",
                   "unicycle_tracking_circle"),
    ControllerCase("UnicycleTracking", "saturation", "a start 3 m from the reference, "
                   "turned away: omega held at omega_max",
                   "unicycle_tracking_circle", {"plant.y0": "-2", "plant.theta0": "0"},
                   pinned=_reaches("controller.omega", OMEGA_MAX)),
    ControllerCase("UnicycleSlidingMode", "sine", "the scenario's sliding mode onto "
                   "y = sin x (sign switching)", "unicycle_smc_sine"),
    ControllerCase("CarPurePursuit", "sine", "the scenario's reversing pursuit of y = cos x",
                   "car_purepursuit_sine"),
    ControllerCase("CarStanley", "sine", "the scenario's reversing Stanley law on y = cos x",
                   "car_stanley_sine"),
)
"""Every case, plants first."""


def cases_of(model: str) -> list[PlantCase | ControllerCase]:
    """The cases of one model, in :data:`CASES` order."""
    return [case for case in CASES if case.model == model]


def uncovered_models() -> list[str]:
    """Models of the registry without a case (a test keeps this empty)."""
    return [name for name in registry.model_names() if not cases_of(name)]
