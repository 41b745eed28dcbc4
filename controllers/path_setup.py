"""The path of a path-following law, from its ``path_*`` parameters.

Every path-following law takes the same path parameters
(:data:`PATH_PARAMETERS`); :func:`path_from_params` turns them into the
:class:`~controllers.paths.Path` and the implicit form the law uses, given
(``path_implicit``) or derived (:func:`implicit_form`, chapter 5).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .errors import ParameterError, PathError
from .implicit_forms import ExpressionForm, ImplicitForm, distance_form
from .implicitization import piecewise_implicit
from .law import LawParameter, symbolic_work
from .paths import Path, PathSpec

__all__ = ["PATH_PARAMETERS", "CURVE_PARAMETERS", "IMPLICIT_METHODS", "implicit_form",
           "path_from_params", "path_only", "form_messages", "path_messages", "turning_radius", "check_turning"]

IMPLICIT_METHODS = ("distance", "chebyshev", "bernstein-lsq", "bernstein")
"""Values of ``path_implicit_method``: how an empty ``path_implicit`` is derived."""

PATH_PARAMETERS = (
    LawParameter("path_x", "String", "cos(l)", "sigma1(l): x coordinate of the path, "
                 "an expression in l"),
    LawParameter("path_y", "String", "sin(l)", "sigma2(l): y coordinate of the path, "
                 "an expression in l"),
    LawParameter("path_implicit", "String", "x**2 + y**2 - 1",
                 "s(x, y): implicit form, the path is its zero level set; empty: derived "
                 "from path_x, path_y by path_implicit_method"),
    LawParameter("path_l0", "Real", 0.0, "Start of the parameter interval"),
    LawParameter("path_l1", "Real", 2 * math.pi, "End of the parameter interval"),
    LawParameter("path_closed", "Boolean", True,
                 "The path is closed with period path_l1 - path_l0"),
    LawParameter("path_points", "String", "",
                 "Waypoints 'x1 y1; x2 y2; ...' instead of path_x, path_y (which must then "
                 "be empty): the path is their spline of degree 7, l its chord length"),
    LawParameter("path_smoothing", "Real", 0.0,
                 "For path_points: 0 passes through every point, else the largest distance "
                 "the smoothed path keeps from them [m]"),
    LawParameter("path_implicit_method", "String", "distance",
                 "How an empty path_implicit is derived: distance (signed distance through "
                 "the closest point, exact), chebyshev, bernstein-lsq or bernstein "
                 "(piecewise polynomial approximation and Sylvester resultant, chapter 5)"),
    LawParameter("path_implicit_pieces", "Integer", 0,
                 "Pieces of the polynomial approximation (0: as few as the tolerance "
                 "allows at a moderate degree)"),
    LawParameter("path_implicit_tol", "Real", 1e-3,
                 "Tolerance of the polynomial approximation: sup of |sigma - p| per "
                 "piece [m]"),
)
"""Path parameters shared by every path-following law (the FMUs' public variables)."""

CURVE_PARAMETERS = tuple(p for p in PATH_PARAMETERS
                         if p.name in ("path_x", "path_y", "path_l0", "path_l1", "path_closed",
                                       "path_points", "path_smoothing"))
"""The path parameters of a law that needs only the curve, not its implicit form
(the geometric comparison laws: sliding mode, pure pursuit, Stanley)."""


def implicit_form(path: Path, method: str = "distance", pieces: int = 0,
                  tol: float = 1e-3) -> ImplicitForm:
    """The implicit form a law uses: the user's, or one derived from ``path``.

    Parameters
    ----------
    path : Path
        With or without ``implicit_expr``.
    method : str
        For an empty ``path_implicit``: one of :data:`IMPLICIT_METHODS`.
    pieces : int
        Pieces of the polynomial approximation (0: chosen automatically).
    tol : float
        Approximation tolerance of the polynomial methods [m].

    Returns
    -------
    ImplicitForm
    """
    if path.implicit_expr is not None:
        return ExpressionForm(path.implicit_expr, path.x_symbol, path.y_symbol)
    if method == "distance":
        return distance_form(path)
    return piecewise_implicit(path, method=method, pieces=pieces, tol=tol)


def path_from_params(p: Mapping[str, Any], name: str) -> tuple[Path, ImplicitForm]:
    """Build the path of a law and its implicit form from the ``path_*`` parameters.

    Parameters
    ----------
    p : mapping
        The law's parameters (:data:`PATH_PARAMETERS` among them).
    name : str
        The law's model name, for messages.

    Returns
    -------
    path : controllers.paths.Path
    form : controllers.implicit_forms.ImplicitForm
        ``path_implicit`` if given, else derived by ``path_implicit_method``.
    """
    method = str(p["path_implicit_method"]).strip()
    if method not in IMPLICIT_METHODS:
        raise ParameterError(f"{name}: path_implicit_method must be one of "
                             f"{', '.join(IMPLICIT_METHODS)}, got {method!r}")
    pieces, tol = p["path_implicit_pieces"], float(p["path_implicit_tol"])
    if isinstance(pieces, bool) or int(pieces) != pieces or not 0 <= int(pieces) <= 256:
        raise ParameterError(f"{name}: path_implicit_pieces must be an integer in "
                             f"[0, 256], got {pieces!r}")
    if not (math.isfinite(tol) and tol > 0.0):
        raise ParameterError(f"{name}: path_implicit_tol must be positive, got {tol:g}")
    path = path_only(p, name)
    with symbolic_work(name):
        form = implicit_form(path, method, int(pieces), tol)
    return path, form


def path_only(p: Mapping[str, Any], name: str) -> Path:
    """Build the path from the ``path_*`` parameters, without deriving its implicit form.

    For what needs only the curve (plots, distances): deriving a form can
    take seconds.
    """
    with symbolic_work(name):
        path = Path(PathSpec(x=p["path_x"], y=p["path_y"], implicit=p.get("path_implicit", ""),
                             l0=float(p["path_l0"]), l1=float(p["path_l1"]),
                             closed=bool(p["path_closed"]), points=p.get("path_points", ""),
                             smoothing=float(p.get("path_smoothing", 0.0))))
    return path


def turning_radius(model_params: Mapping[str, float], phi_max: float | None) -> float | None:
    """The smallest radius the output point can turn on at the steering limit, if known.

    The car's rear axle turns on ``wheelbase / tan(phi_max)``; a trailer
    hitched ``hitch_length`` behind it on ``sqrt(R**2 - hitch_length**2)``
    in the steady turn. None for a plant without steering.
    """
    if phi_max is None or "wheelbase" not in model_params:
        return None
    radius = model_params["wheelbase"] / math.tan(min(abs(phi_max), 0.5 * math.pi))
    hitch = model_params.get("hitch_length")
    if hitch is not None:
        radius = math.sqrt(max(radius * radius - hitch * hitch, 0.0))
    return radius


def check_turning(path: Path, radius: float | None, name: str) -> None:
    """Refuse waypoints whose curve turns tighter than ``radius`` (naming the point).

    Only for paths from points: an expression is the user's curve, points
    are data that a planner may have made too tight for this robot.
    """
    spline = path.spline
    if spline is None or radius is None or radius <= 0.0:
        return
    ls = np.linspace(0.0, spline.length, 8 * spline.pieces + 1)
    dx, dy = spline.values(0, 1, ls), spline.values(1, 1, ls)
    ddx, ddy = spline.values(0, 2, ls), spline.values(1, 2, ls)
    kappa = np.abs(dx * ddy - dy * ddx) / np.hypot(dx, dy) ** 3
    worst = int(np.argmax(kappa))
    if kappa[worst] * radius > 1.0:
        at = spline.nearest_point(float(ls[worst]))
        raise PathError(f"{name}: path_points turns on a radius of {1.0 / kappa[worst]:.3g} m "
                        f"near point {at}, tighter than the {radius:.3g} m this robot turns on "
                        "at phi_max")


def path_messages(path: Path) -> list[tuple[bool, str]]:
    """Log lines about a path from points: its pieces, length and smoothing."""
    spline = path.spline
    if spline is None:
        return []
    kind = "closed" if spline.closed else "open"
    line = (f"path_points: {len(spline.nodes) - int(spline.closed)} points, {kind} spline of "
            f"degree {spline.degree} in {spline.pieces} pieces, l in [0, {spline.length:.6g}]")
    if path.spec.smoothing > 0.0:
        line += (f"; smoothed: at most {spline.deviation:.3g} m from the points "
                 f"(path_smoothing {path.spec.smoothing:g})")
    return [(False, line)]


def form_messages(form: ImplicitForm) -> list[tuple[bool, str]]:
    """Log lines about a derived implicit form: what it is, and its warnings."""
    if form.name == "path_implicit":
        return []
    lines = [(False, f"path_implicit derived: {form.name}")]
    lines += [(True, w) for w in getattr(form, "warnings", ())]
    return lines
