"""The base of the geometric comparison laws: the path frame at the robot.

Sliding mode (thesis 2.3.2), pure pursuit and Stanley steer by the geometry
of the closest point alone: where it is, which way the path runs there, how
far the robot is off it and how the path bends. None of them needs the
implicit form or a symbolic derivation, so they take only the curve
parameters (:data:`~controllers.path_setup.CURVE_PARAMETERS`) and read
everything from the warm-started projection of :class:`~controllers.paths.Path`.

Conventions. Every quantity is taken in the *direction of travel*
(``+1``: along ``sigma'``, ``-1``: against it): the path heading points
that way, the offset is positive to the left of it, the curvature positive
where the path turns left.

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py``:

* ``wrap_angle``: fmus/native/runtime/geometric.c ``wrap_angle``
* ``GeometricPathLaw.frame``: fmus/native/runtime/geometric.c ``geo_frame``
* ``GeometricPathLaw.point_ahead``: fmus/native/runtime/geometric.c ``geo_point_ahead``
"""
from __future__ import annotations

import math
from typing import Any, ClassVar, Mapping, NamedTuple, Sequence

import sympy

from ..plants.model import PlantModel
from .errors import PathError
from .law import ControlLaw
from .path_setup import check_turning, path_messages, path_only, turning_radius
from .policy import CommandLimits

__all__ = ["PathFrame", "GeometricPathLaw", "wrap_angle", "wrapped_angle"]

_ARC_NEWTON_ITERS = 30
"""Newton iterations of the inverse arc length (quadratic: 3-5 suffice)."""
_ARC_TOL = 1e-10
"""The inverse arc length's tolerance, relative to ``max(1, |arc length|)``."""


def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to ``(-pi, pi]``."""
    return math.atan2(math.sin(angle), math.cos(angle))


def wrapped_angle(angle: sympy.Expr) -> sympy.Expr:
    """:func:`wrap_angle` as a SymPy expression, for the laws' compiled commands.

    ``atan2(sin(angle), cos(angle))``: lambdified and printed as C, the same
    operations as :func:`wrap_angle`.
    """
    return sympy.atan2(sympy.sin(angle), sympy.cos(angle))


class PathFrame(NamedTuple):
    """The path seen from a point of the plane, in the direction of travel.

    Attributes
    ----------
    l : float
        Parameter of the closest point (unwrapped on closed curves).
    eta1 : float
        Its arc length from ``path_l0`` [m].
    x, y : float
        The closest point ``sigma(l)`` [m].
    heading : float
        Angle of the path's tangent in the direction of travel [rad].
    offset : float
        Signed distance of the point from the path, positive to the left [m].
    curvature : float
        Signed curvature, positive where the path turns left [1/m].
    tube : float
        ``1 - kappa d``: 1 on the path, 0 at the centre of curvature
        (:meth:`~controllers.paths.Path.tube_margin`).
    """

    l: float
    eta1: float
    x: float
    y: float
    heading: float
    offset: float
    curvature: float
    tube: float


class GeometricPathLaw(ControlLaw):
    """A law that steers by the closest-point frame (no implicit form, no derivation).

    Subclasses set :attr:`plant` and implement
    :meth:`~controllers.law.ControlLaw.evaluate` with :meth:`frame` and
    :attr:`limits`. Parameters they must declare: the curve parameters,
    ``omega_max`` and, for a plant that steers, ``phi_max``.
    """

    plant: ClassVar[PlantModel]

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        p = self.params
        self.path = path_only(p, self.model_name)
        self.model_params = {q.name: float(p[q.name]) for q in self.plant.parameters
                             if q.name in p}
        self.omega_max = float(p["omega_max"])
        phi_max = float(p["phi_max"]) if self.plant.steering is not None else None
        check_turning(self.path, turning_radius(self.model_params, phi_max), self.model_name)
        self.setup_messages += path_messages(self.path)
        self.limits = CommandLimits(self.omega_max, (), phi_max, self.plant.steering)
        """The shared command and steering limits (:class:`~controllers.policy.CommandLimits`)."""
        self._guesses: dict[str, float] = {}  # warm starts, one per projected point

    def frame(self, point: Sequence[float], direction: int, key: str = "output") -> PathFrame:
        """The path frame at the closest point of ``point``.

        Parameters
        ----------
        point : sequence of float
            A point of the plane (the robot's output point, its front axle...).
        direction : {1, -1}
            Direction of travel along the path.
        key : str
            Names the point, so that each projected point keeps its own warm start.

        Raises
        ------
        PathError
            For a non-finite point, a path that cannot be evaluated there, or
            a point at the centre of curvature of its closest point (``1 -
            kappa d <= 0``), where the closest point is not unique and its
            rate, which the laws' feedforward divides by, is unbounded.
        """
        projection = self.path.project(point, self._guesses.get(key))
        l = self._guesses[key] = projection.l
        sx, sy, dx, dy, ddx, ddy = self.path.curve_jet(l, 2)
        speed = math.hypot(dx, dy)
        normal = (-dy / speed, dx / speed)  # left of sigma'
        offset = (point[0] - sx) * normal[0] + (point[1] - sy) * normal[1]
        curvature = (dx * ddy - ddx * dy) / speed ** 3
        heading = math.atan2(direction * dy, direction * dx)
        eta1 = self.path.arc_length(l)
        tube = self.path.tube_margin(l, point)
        if not tube > 0.0:
            raise PathError(f"point ({point[0]:.6g}, {point[1]:.6g}) is at the centre of "
                            f"curvature of its closest path point (l = {l:.6g}, 1 - kappa d = "
                            f"{tube:.3g}): the closest point is not unique there")
        return PathFrame(l, eta1, sx, sy, heading, direction * offset, direction * curvature,
                         tube)

    def point_ahead(self, frame: PathFrame, distance: float, direction: int) -> tuple[float, float]:
        """The path point ``distance`` metres of arc length ahead of ``frame``'s closest point.

        An open path ends at its ends: the point is clamped there.
        """
        target = frame.eta1 + direction * distance
        if self.path.perimeter is None:
            target = min(max(target, 0.0), self.path.length)
        l = frame.l + direction * distance / self.path.arc_speed(frame.l)
        for _ in range(_ARC_NEWTON_ITERS):
            if self.path.perimeter is None:
                l = min(max(l, self.path.l0), self.path.l1)
            error = self.path.arc_length(l) - target
            if abs(error) <= _ARC_TOL * max(1.0, abs(target)):
                break
            l -= error / self.path.arc_speed(l)
        else:
            raise PathError(f"cannot find the path point at arc length {target:.6g}")
        x, y = self.path.point(l)
        return float(x), float(y)
