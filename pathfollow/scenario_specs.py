"""The shipped scenarios, one spec each; ``ssp/<name>.ssd`` is generated from them.

A scenario is its name, the one-line description ``pathfollow list`` prints,
the header comment that says which gains and starts we chose and why (the
thesis rarely states them), the plant and controller models with the
parameter values that differ from the FMUs' defaults, and the default
experiment. Connectors and connections are derived from the models'
interfaces by :mod:`pathfollow.ssd_writer`.

Adding a scenario: append a :class:`Scenario` to :data:`SCENARIOS`, then run
``python -m pathfollow.ssd_writer`` and commit the new ``.ssd``. A scenario on
waypoints reads them from ``ssp/waypoints/`` (:func:`waypoints`) and carries
them inline, as ``path_points``, so that its ``.ssd`` is self-contained.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Union

__all__ = ["Value", "Scenario", "ScenarioSpecError", "SCENARIOS", "scenario_spec", "waypoints"]

Value = Union[float, int, bool, str]
"""A parameter value; its SSV type is the one the FMU declares for the name."""


class ScenarioSpecError(ValueError):
    """A scenario spec that names an unknown model or parameter, or a bad value."""


@dataclass(frozen=True)
class Scenario:
    """One scenario: a plant and a controller wired by signal name.

    Attributes
    ----------
    name : str
        The ``.ssd`` stem and the system's name.
    description : str
        One line, the SSD's ``description`` attribute.
    comment : str
        The header comment: the choices the thesis leaves open. The writer
        adds where the values sit.
    plant, controller : str
        FMU model names (:data:`pathfollow.fmus.registry.FMUS`).
    plant_parameters, controller_parameters : dict
        Parameter name -> value, written in this order.
    stop_time : float
        DefaultExperiment stop time [s].
    start_time : float
        DefaultExperiment start time [s].
    """

    name: str
    description: str
    comment: str
    plant: str
    plant_parameters: dict[str, Value]
    controller: str
    controller_parameters: dict[str, Value]
    stop_time: float
    start_time: float = field(default=0.0)


def waypoints(name: str) -> str:
    """``path_points`` of the file ``ssp/waypoints/<name>`` (every double exact)."""
    from pathlib import Path

    from .controllers.waypoints import format_points, parse_points_csv
    file = Path(__file__).resolve().parents[1] / "ssp" / "waypoints" / name
    return format_points(parse_points_csv(file.read_text(), name))


def scenario_spec(name: str) -> Scenario:
    """Return the spec of a scenario by name.

    Raises
    ------
    ScenarioSpecError
        For an unknown name, listing the known ones.
    """
    for scenario in SCENARIOS:
        if scenario.name == name:
            return scenario
    raise ScenarioSpecError(f"no scenario spec named '{name}' (scenarios: "
                            f"{', '.join(s.name for s in SCENARIOS)})")


SCENARIOS: tuple[Scenario, ...] = (
    Scenario(
        name="car_dtfl_cassini",
        description=(
            "Chapter 5: car-like robot, dynamic TFL on the Cassinian oval (5.23), a = 1, b = "
            "1.25, given only parametrically (implicit form derived), eta2_ref = 0.5"),
        comment=(
            "Thesis chapter 5: the Cassinian oval (5.23) with a = 1, b = 1.25 (the thesis states"
            " no constants), given only parametrically: path_implicit is empty, so the "
            "controller derives it (path_implicit_method: distance by default; chebyshev, "
            "bernstein-lsq, bernstein with --set). Start 0.3 m outside the oval at (1.9, 0), "
            "heading pi/2, speed ref 0.5."
            " hold = average: the controller holds the mean of its law over each "
            "step, predicted with its model, second order in h (zoh: --set controller.hold=zoh)."),
        plant="Car",
        plant_parameters=dict(x0=1.9, y0=0.0, theta0=math.pi / 2, phi0=0.0, wheelbase=0.5),
        controller="CarDTFL",
        controller_parameters=dict(
            path_x="sqrt(cos(2*l) + sqrt(1.25**4 - 1 + cos(2*l)**2))*cos(l)",
            path_y="sqrt(cos(2*l) + sqrt(1.25**4 - 1 + cos(2*l)**2))*sin(l)", path_implicit="",
            path_implicit_method="distance", path_l0=0.0, path_l1=2 * math.pi, path_closed=True,
            v_nominal=0.5, speed_ref="0.5", wheelbase=0.5, zeta1_0=0.0, zeta2_0=0.0,
            transversal_poles="-3, -3, -3",
            hold="average"),
        stop_time=30,
    ),
    Scenario(
        name="car_dtfl_lane_change",
        description=(
            "Beyond the thesis: car-like robot, dynamic TFL on a planner's lane change "
            "(ssp/waypoints/lane_change.csv, open, a point every 2.5 m) at 2 m/s"),
        comment=(
            "A path from data: 35 waypoints of a 3.5 m lane change over 25 m between two "
            "straights, interpolated by the spline of degree 7 in chord length (path_points; "
            "path_x and path_y empty, the implicit form the exact signed distance). Start 0.3 m "
            "left of the first point, heading +x, wheels straight; speed ref 2 m/s, transversal "
            "poles as car_dtfl_sine. hold = average: the controller holds the mean of its law "
            "over each step, predicted with its model, second order in h."),
        plant="Car",
        plant_parameters=dict(x0=0.0, y0=0.3, theta0=0.0, phi0=0.0, wheelbase=1.0),
        controller="CarDTFL",
        controller_parameters=dict(path_x="", path_y="", path_implicit="",
            path_points=waypoints("lane_change.csv"), path_closed=False, v_nominal=1.0,
            speed_ref="2", wheelbase=1.0, zeta1_0=0.0, zeta2_0=0.0, hold="average"),
        stop_time=35,
    ),
    Scenario(
        name="car_dtfl_poly",
        description=(
            "Fig. 3.8: car-like robot, dynamic TFL on Example 3.4.1 (l^4 - l + 1, l^3 + l + 1), "
            "not unit speed, eta2_ref = 0.5"),
        comment=(
            "Thesis Fig. 3.8: x(0) = (6, -3, 3pi/4, 0, 0, 0), eta2_ref = 0.5. The start lies on "
            "the curve (lambda = -1.38) about 15 degrees off its tangent; v_nominal = 0.5; "
            "transversal poles -3."
            " hold = average: the controller holds the mean of its law over each "
            "step, predicted with its model, second order in h (zoh: --set controller.hold=zoh)."),
        plant="Car",
        plant_parameters=dict(x0=6.0, y0=-3.0, theta0=3 * math.pi / 4, phi0=0.0, wheelbase=1.0),
        controller="CarDTFL",
        controller_parameters=dict(path_x="l**4 - l + 1", path_y="l**3 + l + 1",
            path_implicit=("-y**4 + x**3 + 7*y**3 + 4*x*y**2 - 5*x**2 - 22*y**2 - 13*x*y"
                           " + 18*x + 34*y - 23"),
            path_l0=-2.5, path_l1=2.5, path_closed=False, v_nominal=0.5, speed_ref="0.5",
            wheelbase=1.0, zeta1_0=0.0, zeta2_0=0.0, transversal_poles="-3, -3, -3",
            hold="average"),
        stop_time=30,
    ),
    Scenario(
        name="car_dtfl_sine",
        description=(
            "Fig. 3.5: car-like robot, dynamic TFL (Algorithm 1) on sigma = (l, cos l), speed "
            "ref (3.26): -0.5 then -1 at t = 10"),
        comment=(
            "Thesis Fig. 3.5, speed reference (3.26). The thesis gives no start: with a negative"
            " reference the robot must move along -sigma', so it starts heading -x (theta = pi) "
            "with v = v_nominal = 0.5 forward, 0.7 m below the crest at x = 0."
            " hold = average: the controller holds the mean of its law over each "
            "step, predicted with its model, second order in h (zoh: --set controller.hold=zoh)."),
        plant="Car",
        plant_parameters=dict(x0=0.0, y0=0.3, theta0=math.pi, phi0=0.0, wheelbase=1.0),
        controller="CarDTFL",
        controller_parameters=dict(path_x="l", path_y="cos(l)", path_implicit="y - cos(x)",
            path_closed=False, path_l0=-40.0, path_l1=10.0, v_nominal=0.5,
            speed_ref="-0.5 - 0.5*step(t - 10)", wheelbase=1.0, zeta1_0=0.0, zeta2_0=0.0,
            hold="average"),
        stop_time=20,
    ),
    Scenario(
        name="car_dtfl_sine_decay",
        description=(
            "Fig. 3.6: car-like robot, dynamic TFL on sigma = (l, cos l), speed ref (3.27) "
            "decaying oscillation around -0.4"),
        comment=(
            "Thesis Fig. 3.6, speed reference (3.27), a function of time. Start as car_dtfl_sine"
            " (heading -x, the reference being negative), v_nominal = 0.4, the reference's mean."
            " hold = average: the controller holds the mean of its law over each "
            "step, predicted with its model, second order in h (zoh: --set controller.hold=zoh)."),
        plant="Car",
        plant_parameters=dict(x0=0.0, y0=0.3, theta0=math.pi, phi0=0.0, wheelbase=1.0),
        controller="CarDTFL",
        controller_parameters=dict(path_x="l", path_y="cos(l)", path_implicit="y - cos(x)",
            path_closed=False, path_l0=-40.0, path_l1=10.0, v_nominal=0.4,
            speed_ref="-(1/5)*(exp(-0.1*t)*0.6*sin(t - pi/3) + 2)", wheelbase=1.0, zeta1_0=0.0,
            zeta2_0=0.0,
            hold="average"),
        stop_time=40,
    ),
    Scenario(
        name="car_dtfl_sine_pathspeed",
        description=(
            "Fig. 3.7: car-like robot, dynamic TFL on sigma = (l, cos l), speed ref (3.28) = "
            "sin(eta1)/5 + 2, a function of arc length"),
        comment=(
            "Thesis Fig. 3.7, speed reference (3.28), a function of the arc length eta1. The "
            "reference is positive: the robot starts heading +x at v_nominal = 2, 0.3 m above "
            "the crest at x = 0 (outside the bend: below it, inside the radius of curvature, the"
            " closest point moves 3.3 times faster than the robot and the tangential loop brakes"
            " it to a stop). At 2 m/s the zero-order hold costs more, so the transversal poles "
            "are -4 (the thesis: transversal gains much larger than tangential ones)."
            " hold = average: the controller holds the mean of its law over each "
            "step, predicted with its model, second order in h (zoh: --set controller.hold=zoh)."),
        plant="Car",
        plant_parameters=dict(x0=0.0, y0=1.3, theta0=0.0, phi0=0.0, wheelbase=1.0),
        controller="CarDTFL",
        controller_parameters=dict(path_x="l", path_y="cos(l)", path_implicit="y - cos(x)",
            path_closed=False, path_l0=-10.0, path_l1=60.0, v_nominal=2.0,
            speed_ref="(1/5)*sin(eta1) + 2", wheelbase=1.0, zeta1_0=0.0, zeta2_0=0.0,
            transversal_poles="-4, -4, -4",
            hold="average"),
        stop_time=20,
    ),
    Scenario(
        name="car_dtfl_track",
        description=(
            "Beyond the thesis: car-like robot, dynamic TFL around a closed track of unevenly "
            "spaced waypoints (ssp/waypoints/track.csv) at 1 m/s"),
        comment=(
            "A path from data: 41 waypoints 0.5 to 2.5 m apart on a track of two 16 m straights "
            "and half circles of radius 5 m, interpolated by the periodic spline of degree 7 in "
            "chord length (its curvature rises smoothly where the drawn track's jumps). Start "
            "0.3 m outside the lower straight, heading +x, wheels straight; speed ref 1 m/s, one "
            "lap in about 63 s. hold = average: the controller holds the mean of its law over "
            "each step, predicted with its model, second order in h."),
        plant="Car",
        plant_parameters=dict(x0=-8.0, y0=-5.3, theta0=0.0, phi0=0.0, wheelbase=1.0),
        controller="CarDTFL",
        controller_parameters=dict(path_x="", path_y="", path_implicit="",
            path_points=waypoints("track.csv"), path_closed=True, v_nominal=1.0,
            speed_ref="1", wheelbase=1.0, zeta1_0=0.0, zeta2_0=0.0, hold="average"),
        stop_time=70,
    ),
    Scenario(
        name="car_purepursuit_sine",
        description=(
            "Beyond 2.3: car-like robot, pure pursuit on sigma = (l, cos l), speed ref (3.26) as "
            "car_dtfl_sine: the comparison law"),
        comment=(
            "Pure pursuit (Coulter 1992) against car_dtfl_sine: the same path, start, model and "
            "speed reference (3.26), -0.5 then -1 at t = 10 (negative: travel towards -x). "
            "Tuned on a grid (lookahead 0.3, 0.5, 1 m x lookahead_gain 0, 0.1, 0.25 s; this "
            "reference and -2 m/s from plant.y0 = 1.3; h = 0.01 and 0.05): 0.3 m + 0.1 s |v| "
            "is the smallest tail error that stays stable in all four (0.3 m alone diverges at "
            "2 m/s, h = 0.05). Steering servo gain 10 1/s. The 2 m/s comparison: "
            "docs/comparison.md, pathfollow compare."),
        plant="Car",
        plant_parameters=dict(x0=0.0, y0=0.3, theta0=math.pi, phi0=0.0, wheelbase=1.0),
        controller="CarPurePursuit",
        controller_parameters=dict(path_x="l", path_y="cos(l)", path_closed=False,
            path_l0=-40.0, path_l1=10.0, speed_ref="-0.5 - 0.5*step(t - 10)", wheelbase=1.0,
            lookahead=0.3, lookahead_gain=0.1),
        stop_time=20,
    ),
    Scenario(
        name="car_stanley_sine",
        description=(
            "Beyond 2.3: car-like robot, Stanley on sigma = (l, cos l), speed ref (3.26) as "
            "car_dtfl_sine: the comparison law"),
        comment=(
            "Stanley (Thrun et al. 2006) against car_dtfl_sine: the same path, start, model and "
            "speed reference (3.26), -0.5 then -1 at t = 10. Cross-track gain 1 1/s, softening "
            "0.1 m/s, steering servo gain 10 1/s. Stanley steers the front axle onto the path; "
            "the path error is measured, as for every law, at the rear axle (the car's output "
            "point (3.2))."),
        plant="Car",
        plant_parameters=dict(x0=0.0, y0=0.3, theta0=math.pi, phi0=0.0, wheelbase=1.0),
        controller="CarStanley",
        controller_parameters=dict(path_x="l", path_y="cos(l)", path_closed=False,
            path_l0=-40.0, path_l1=10.0, speed_ref="-0.5 - 0.5*step(t - 10)", wheelbase=1.0),
        stop_time=20,
    ),
    Scenario(
        name="car_tfl_circle",
        description=(
            "Section 3.6: car-like robot, fixed-speed TFL (3.32) on the unit circle, v = 1, "
            "from the nominal path-following manifold; robustness via --set plant.wheelbase=1.1"),
        comment=(
            "Thesis section 3.6 on the unit circle (the thesis shows only y = cos x, Fig. 3.9): "
            "s = x^2 + y^2 - 1, nominal model l = 1, v = 1, the default gains k = 8, 12, 6 "
            "(poles -2). Start on the nominal path-following manifold, xi = 0: on the circle at "
            "(1, 0), heading pi/2 (counterclockwise), steering at the nominal atan(l kappa) = "
            "pi/4. With plant.wheelbase = l the robot stays on the circle; with l + delta every "
            "departure is the mismatch's, and it settles on the circle of radius R = sqrt(1 + "
            "2 k3 v^2 delta / (k1 l)) (docs/robustness.md)."),
        plant="Car",
        plant_parameters=dict(x0=1.0, y0=0.0, theta0=math.pi / 2, phi0=math.pi / 4,
                              wheelbase=1.0),
        controller="CarTFL",
        controller_parameters=dict(path_x="cos(l)", path_y="sin(l)",
            path_implicit="x**2 + y**2 - 1", path_l0=0.0, path_l1=2 * math.pi, path_closed=True,
            v_nominal=1.0, wheelbase=1.0),
        stop_time=30,
    ),
    Scenario(
        name="car_tfl_sine",
        description=(
            "Fig. 3.9: car-like robot, fixed-speed TFL (3.32) on y = cos(x), v = 1; robustness "
            "via --set plant.wheelbase=1.1"),
        comment=(
            "Thesis Fig. 3.9 (section 3.6): nominal model l = 1; set plant.wheelbase to 1 + "
            "delta (delta = 0.1, 0.5, 1, 50 in the thesis) for the robustness study. Start 0.7 m"
            " below the crest at x = 0 (inside the radius of curvature 1, so the closest point "
            "is unique), heading +x, wheels straight."
            " hold = average: the controller holds the mean of its law over each "
            "step, predicted with its model, second order in h (zoh: --set controller.hold=zoh)."),
        plant="Car",
        plant_parameters=dict(x0=0.0, y0=0.3, theta0=0.0, phi0=0.0, wheelbase=1.0),
        controller="CarTFL",
        controller_parameters=dict(path_x="l", path_y="cos(l)", path_implicit="y - cos(x)",
            path_l0=-10.0, path_l1=60.0, path_closed=False, v_nominal=1.0, wheelbase=1.0,
            hold="average"),
        stop_time=30,
    ),
    Scenario(
        name="trailer_adtfl_circle",
        description=(
            "Figs. 4.6, 4.7: car with one trailer, approximate dynamic TFL (4.15-4.19) on the "
            "unit circle, speed ref -0.2 then -0.4 at t = 20"),
        comment=(
            "Thesis Figs. 4.6, 4.7, start x01 of 4.4.1 (x02: --set plant.x0=1.1). The thesis "
            "gives no d1, l or v: x01 puts the trailer axle on the unit circle, tangent to it, "
            "with the car turning steadily, only for d1 = 0.1 and l near 0.1 (hitch_length = "
            "wheelbase = 0.1). Its reference -0.2, -0.4 with x6 = zeta1 = 0.1 reads "
            "consistently as forward driving at 0.2 then 0.4 m/s counterclockwise along a "
            "circle parametrized clockwise, sigma = (cos l, -sin l), so eta2 = -v: v_nominal "
            "= 0.1, zeta1_0 = 0.1. Read literally (sigma counterclockwise) the speed must "
            "pass through zero, where D is singular, and the trailer would reverse; see "
            "docs/trailer.md."),
        plant="Trailer",
        plant_parameters=dict(x0=1.0, y0=0.1, theta0=1.6705, phi0=0.1042, theta_trailer0=1.5708,
            wheelbase=0.1, hitch_length=0.1),
        controller="TrailerADTFL",
        controller_parameters=dict(path_x="cos(l)", path_y="-sin(l)",
            path_implicit="x**2 + y**2 - 1", path_l0=0.0, path_l1=2 * math.pi, path_closed=True,
            v_nominal=0.1, speed_ref="-0.2 - 0.2*step(t - 20)", wheelbase=0.1,
            hitch_length=0.1, zeta1_0=0.1, zeta2_0=0.0),
        stop_time=40,
    ),
    Scenario(
        name="trailer_adtfl_sine",
        description=(
            "Beyond chapter 4: car with one trailer, approximate dynamic TFL on y = cos(x), "
            "speed ref 0.3"),
        comment=(
            "Beyond the thesis: the trailer laws on the sinusoid of chapter 3 (radius of "
            "curvature 1 at the crests, ten times d1 = l = 0.1). Start with the trailer axle "
            "0.1 m below the crest at x = 0, car and trailer heading +x, driving forward at "
            "the reference 0.3 m/s."
            " hold = average: the controller holds the mean of its law over each "
            "step, predicted with its model, second order in h (zoh: --set controller.hold=zoh)."),
        plant="Trailer",
        plant_parameters=dict(x0=0.1, y0=0.9, theta0=0.0, phi0=0.0, theta_trailer0=0.0,
            wheelbase=0.1, hitch_length=0.1),
        controller="TrailerADTFL",
        controller_parameters=dict(path_x="l", path_y="cos(l)", path_implicit="y - cos(x)",
            path_l0=-10.0, path_l1=60.0, path_closed=False, v_nominal=0.3, speed_ref="0.3",
            wheelbase=0.1, hitch_length=0.1, zeta1_0=0.0, zeta2_0=0.0,
            hold="average"),
        stop_time=40,
    ),
    Scenario(
        name="trailer_atfl_circle",
        description=(
            "Figs. 4.2, 4.3: car with one trailer, approximate TFL (4.12, 4.14) on the unit "
            "circle, v = 0.2"),
        comment=(
            "Thesis Figs. 4.2, 4.3, start x01 of 4.3.1 (x02: --set plant.x0=1.2). The thesis "
            "gives no d1, l or v: x01 puts the trailer axle on the unit circle, tangent to it, "
            "with the car turning steadily, only for d1 = 0.1 and l near 0.1 (hitch_length = "
            "wheelbase = 0.1); v = 0.2 forward (counterclockwise, the direction x01 heads), "
            "the first speed of section 4.4.1. Transversal poles -2 (k = -16, -32, -24, -8)."),
        plant="Trailer",
        plant_parameters=dict(x0=1.0, y0=0.1, theta0=1.67, phi0=0.1, theta_trailer0=1.57,
            wheelbase=0.1, hitch_length=0.1),
        controller="TrailerATFL",
        controller_parameters=dict(path_x="cos(l)", path_y="sin(l)",
            path_implicit="x**2 + y**2 - 1", path_l0=0.0, path_l1=2 * math.pi, path_closed=True,
            v_nominal=0.2, wheelbase=0.1, hitch_length=0.1),
        stop_time=40,
    ),
    Scenario(
        name="unicycle_dtfl_circle",
        description=(
            "Fig. 2.7: unicycle, dynamic TFL (2.22, 2.12, 2.24) on the unit circle, speed ref "
            "-0.5 then -1.5 at t = 10"),
        comment=(
            "Thesis Fig. 2.7: x(0) = (0.8, 0.8, pi/4, 0), v = 1, eta2_ref = -0.5 for t < 10 s, "
            "-1.5 after (clockwise)."),
        plant="Unicycle",
        plant_parameters=dict(x0=0.8, y0=0.8, theta0=math.pi / 4),
        controller="UnicycleDTFL",
        controller_parameters=dict(path_x="cos(l)", path_y="sin(l)",
            path_implicit="x**2 + y**2 - 1", path_l0=0.0, path_l1=2 * math.pi, path_closed=True,
            v_nominal=1.0, speed_ref="-0.5 - step(t - 10)", zeta1_0=0.0),
        stop_time=20,
    ),
    Scenario(
        name="unicycle_smc_sine",
        description=(
            "Fig. 2.10: unicycle, sliding-mode path following (thesis 2.3.2) on y = sin(x), v = "
            "1, from the start of unicycle_tfl_sine: the comparison law"),
        comment=(
            "Thesis Fig. 2.10: the thesis states neither start nor gains; the start is "
            "unicycle_tfl_sine's (1 m above the curve at x = 0, heading +x), so that the two "
            "compare directly. omega = -M sgn(s_theta) with M = 3 rad/s (above max "
            "|theta_ref'|, about 2 rad/s here) and theta_ref = psi - atan(c e), c = 1 1/m (the "
            "thesis leaves theta_ref open). The boundary-layer variants: --set "
            "controller.switching=tanh (or sat). pathfollow compare unicycle_smc_sine "
            "unicycle_tfl_sine draws Fig. 2.10."),
        plant="Unicycle",
        plant_parameters=dict(x0=0.0, y0=1.0, theta0=0.0),
        controller="UnicycleSlidingMode",
        controller_parameters=dict(path_x="l", path_y="sin(l)", path_l0=-10.0, path_l1=40.0,
            path_closed=False, v_nominal=1.0, M=3.0, c=1.0, switching="sign"),
        stop_time=20,
    ),
    Scenario(
        name="unicycle_tfl_circle",
        description="Fig. 2.4: unicycle, fixed-speed TFL (2.10, 2.12) on the unit circle, v = 1",
        comment=(
            "Thesis Fig. 2.4: the thesis draws several starts without stating them; this one "
            "starts outside the circle, below it, heading +x."),
        plant="Unicycle",
        plant_parameters=dict(x0=0.3, y0=-1.5, theta0=0.0),
        controller="UnicycleTFL",
        controller_parameters=dict(path_x="cos(l)", path_y="sin(l)",
            path_implicit="x**2 + y**2 - 1", path_l0=0.0, path_l1=2 * math.pi, path_closed=True,
            v_nominal=1.0),
        stop_time=20,
    ),
    Scenario(
        name="unicycle_tfl_circle_fig29",
        description=(
            "Fig. 2.9: unicycle, fixed-speed TFL on the unit circle from the tracker's start (0, "
            "1.2): the path-following side of the comparison"),
        comment=(
            "Thesis Fig. 2.9, the TFL run beside unicycle_tracking_circle: the same start x(0) "
            "= 0, y(0) = 1.2, theta0 = pi (so both go round counterclockwise, as the tracker's "
            "target does), v = 1 (the target's speed), the default transversal gains. "
            "pathfollow compare unicycle_tracking_circle unicycle_tfl_circle_fig29 draws Fig. "
            "2.9."),
        plant="Unicycle",
        plant_parameters=dict(x0=0.0, y0=1.2, theta0=math.pi),
        controller="UnicycleTFL",
        controller_parameters=dict(path_x="cos(l)", path_y="sin(l)",
            path_implicit="x**2 + y**2 - 1", path_l0=0.0, path_l1=2 * math.pi, path_closed=True,
            v_nominal=1.0),
        stop_time=20,
    ),
    Scenario(
        name="unicycle_tfl_line",
        description="Fig. 2.5(a): unicycle, fixed-speed TFL on the straight line y = x, v = 1",
        comment=(
            "Thesis Fig. 2.5(a): the thesis does not state the line or the starts; y = x, start "
            "2 m below it, heading +x."),
        plant="Unicycle",
        plant_parameters=dict(x0=0.0, y0=-2.0, theta0=0.0),
        controller="UnicycleTFL",
        controller_parameters=dict(path_x="l", path_y="l", path_implicit="y - x", path_l0=-10.0,
            path_l1=40.0, path_closed=False, v_nominal=1.0),
        stop_time=20,
    ),
    Scenario(
        name="unicycle_tfl_recorded_loop",
        description=(
            "Beyond the thesis: unicycle, TFL on a noisy recorded loop (ssp/waypoints/"
            "recorded_loop.csv, 180 fixes, 3 cm noise) smoothed to within 0.1 m"),
        comment=(
            "A path from data: 180 position fixes of an ellipse of semi-axes 12 and 7 m with "
            "3 cm of noise. Interpolating them would make the robot follow the noise; "
            "path_smoothing = 0.1 fits the smoothing spline of degree 7 that stays within "
            "0.1 m of every fix (the controller logs the distance reached). Start 0.5 m outside "
            "the loop at (12.5, 0), heading +y, v = 1. hold = average: the controller holds "
            "the mean of its law over each step, predicted with its model, second order in h."),
        plant="Unicycle",
        plant_parameters=dict(x0=12.5, y0=0.0, theta0=math.pi / 2),
        controller="UnicycleTFL",
        controller_parameters=dict(path_x="", path_y="", path_implicit="",
            path_points=waypoints("recorded_loop.csv"), path_smoothing=0.1, path_closed=True,
            v_nominal=1.0, hold="average"),
        stop_time=60,
    ),
    Scenario(
        name="unicycle_tfl_sine",
        description="Fig. 2.5(b): unicycle, fixed-speed TFL on y = sin(x), v = 1",
        comment=(
            "Thesis Fig. 2.5(b): the starts are not stated; this one is 1 m above the curve at x"
            " = 0, heading +x."
            " hold = average: the controller holds the mean of its law over each "
            "step, predicted with its model, second order in h (zoh: --set controller.hold=zoh)."),
        plant="Unicycle",
        plant_parameters=dict(x0=0.0, y0=1.0, theta0=0.0),
        controller="UnicycleTFL",
        controller_parameters=dict(path_x="l", path_y="sin(l)", path_implicit="y - sin(x)",
            path_l0=-10.0, path_l1=40.0, path_closed=False, v_nominal=1.0,
            hold="average"),
        stop_time=20,
    ),
    Scenario(
        name="unicycle_tracking_circle",
        description=(
            "Fig. 2.9: unicycle, trajectory tracking (Kanayama, thesis 2.3.1) of (cos t, sin t) "
            "from (0, 1.2): the comparison law"),
        comment=(
            "Thesis Fig. 2.9: reference (x_r, y_r) = (cos t, sin t), start x(0) = 0, y(0) = "
            "1.2; the thesis gives no heading or gains: theta0 = pi (heading the way the target "
            "circles, counterclockwise), the published law of [30] "
            "with k_x = 2, k_y = 4, k_theta = 4 (error poles near -2 at v_r = 1); its (2.30) "
            "is garbled (docs/errata.md)."),
        plant="Unicycle",
        plant_parameters=dict(x0=0.0, y0=1.2, theta0=math.pi),
        controller="UnicycleTracking",
        controller_parameters=dict(ref_x="cos(t)", ref_y="sin(t)"),
        stop_time=20,
    ),
)
"""Every shipped scenario, in file-name order."""
