"""Robustness of transverse feedback linearization to a wrong wheelbase (thesis 3.6).

The car's true wheelbase is ``l + delta`` (plant parameter ``wheelbase``)
while the controller's model assumes ``l`` (controller parameter
``wheelbase``, :func:`pathfollow.controllers.path_law.model_parameters`).
This module holds the pieces of the study of section 3.6 (eqs. 3.29-3.40,
Lemma 3.6.1, Fig. 3.9); ``benchmarks/robustness_study.py`` puts them
together and ``docs/robustness.md`` explains them.

The perturbation (3.34)
-----------------------
The controller computes its transversal states ``xi = (alpha, L_f alpha,
L_f^2 alpha)`` and ``L_f^3 alpha``, ``L_g L_f^2 alpha`` with its model
``f`` (wheelbase ``l``); the robot moves with ``f'`` (``l + delta``). ``g``
(the steering rate enters ``phi' = u``) does not depend on the wheelbase,
so the law's cancellation of ``L_g L_f^2 alpha u`` is exact and

    xi1' = xi2,  xi2' = xi3 + psi,  xi3' = -k1 xi1 - k2 xi2 - k3 xi3 + varsigma

with ``psi = (L_f' - L_f) xi2`` and ``varsigma = (L_f' - L_f) xi3``
(:func:`derive_perturbation`). Only ``theta' = v tan(phi) / l`` differs
between the two fields, so

    p = (0, psi, varsigma) = epsilon * d xi / d theta,
    epsilon = v tan(phi) (1 / (l + delta) - 1 / l) = -(delta / (l + delta)) v tan(phi) / l.

On the path (``xi = 0``) the nominal steering is ``tan(phi) = l kappa``, so
``psi = -(delta / (l + delta)) v^2 kappa (s_y cos(theta) - s_x sin(theta))``:
``psi`` does not vanish where the path curves, as the thesis says (``varsigma``
may: on the circle it is 0 on the whole manifold). For the dynamic law
(``dynamic=True``) the same holds with the speed ``v + zeta1``, and ``xi3`` has
the ``zeta2`` term of the acceleration.

Lemma 3.6.1 (Khalil, Lemma 9.3)
-------------------------------
``V(xi) = xi^T P xi`` with ``P A + A^T P = -I`` (:func:`lemma_constants`):
``c1 = lambda_min(P)``, ``c2 = lambda_max(P)`` (Rayleigh), ``c3 = 1``
(``dV/dxi A xi = xi^T (P A + A^T P) xi = -|xi|^2``) and ``c4 = 2 lambda_max(P)``
(``|dV/dxi| = |2 P xi| <= 2 lambda_max(P) |xi|``). If ``|p| <= delta_tilde <
c3/c4 sqrt(c1/c2) theta r`` on the ball ``D = {|xi| < r}`` and ``|xi(t0)| <
sqrt(c1/c2) r``, then ``|xi(t)|`` is ultimately bounded by ``b = c4/c3
sqrt(c2/c1) delta_tilde / theta`` (3.40). ``delta_tilde`` is the supremum of
``|p|`` over the tube of the states whose ``xi`` lies in ``D``
(:func:`tube_states`, :func:`tube_supremum`), sampled: a lower estimate, so a
bound built on it can only be optimistic.

The steady circle
-----------------
On the unit circle (``s = x^2 + y^2 - 1``) the robot settles on the circle
of radius ``R`` about the origin with constant steering, ``tan(phi) =
(l + delta) / R``. There the controller computes ``xi = (R^2 - 1, 0, -2 v^2
delta / l)`` and ``L_f^3 alpha = 0``, so ``omega = 0`` requires ``k1 (R^2 -
1) + k3 xi3 = 0``:

    R = sqrt(1 + 2 k3 v^2 delta / (k1 l)),   d = R - 1,

independent of ``k2`` (:func:`circle_steady_state`, derived symbolically by
:func:`derive_circle_steady_state`). The implemented law bounds the approach
(``xi1`` saturated at ``max_approach |v| |grad s| k2 / k1``, policy 1 of
:mod:`pathfollow.controllers.tfl`); once ``R^2 - 1`` exceeds that, ``R = k3
|v| delta / (max_approach k2 l)``. :func:`circle_linearization` gives the
eigenvalues of the true closed loop there, for the implemented law
(:func:`law_omega`) or for the plain law (3.32) (:func:`plain_law_omega`, no
bounded approach, no limits; :func:`run_plain_law` integrates it in continuous
time, as the thesis simulates).

Runs
----
:func:`run_deltas` runs a scenario once per ``delta`` through our SSP master
(``RunOptions.overrides`` sets ``plant.wheelbase``) and measures each run with
:mod:`pathfollow.metrics` (:class:`DeltaRun`; a run that stops early is a
record, not an exception); :func:`delta_overrides` and :func:`summarize_run` are
the pieces a parameter sweep needs per run. :func:`plot_figure_39` draws Fig. 3.9.
"""
from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence, cast

import numpy as np
import sympy
from numpy.typing import NDArray

from ..controllers.errors import one_line
from ..controllers.expressions import parse_expression
from ..controllers.lie import lie_chain, lie_derivative
from ..controllers.paths import Path
from ..metrics import Metrics, closest_points, compute_metrics, path_speed, settled
from ..plants.car import columns as car_columns

if TYPE_CHECKING:  # annotations only: the master is imported when a run is made
    from ..ssp.master import SimulationResult

__all__ = [
    "THESIS_DELTAS", "STUDY_DELTAS", "DEFAULT_THETA", "transversal_matrix", "LemmaConstants",
    "lemma_constants", "Perturbation", "derive_perturbation", "CompiledPerturbation",
    "compile_perturbation", "sphere_directions", "Tube", "tube_states", "tube_supremum",
    "regular_radius", "LemmaVerdict", "lemma_verdict", "critical_delta", "CircleSteadyState",
    "circle_steady_state", "derive_circle_steady_state", "circle_steady_state_numeric",
    "circle_linearization", "Omega", "law_omega", "plain_law_omega", "stability_limit",
    "PlainRun", "run_plain_law", "DeltaRun", "delta_overrides", "summarize_run", "run_deltas",
    "plot_figure_39", "travel_direction",
]

THESIS_DELTAS = (0.1, 0.5, 1.0, 50.0)
"""The wheelbase errors of Fig. 3.9 (a)-(d) [m]."""

STUDY_DELTAS = (0.0, 0.001, 0.002, 0.005, 0.01, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0,
                50.0)
"""The study's wheelbase errors: the thesis's four and the points between [m]."""

_TIME_PREFIX = re.compile(r"^(\w+: )?t = [^:]*: ")
"""``controller: t = 1.98: `` before a log message."""

DEFAULT_THETA = 0.9
"""The lemma's ``theta`` in (0, 1): ``b`` scales with ``1/theta``, the admissible bound with
``theta``."""


# ----------------------------------------------------------------- Lemma 3.6.1

def transversal_matrix(gains: Sequence[float]) -> np.ndarray:
    """Return ``A`` of (3.35) for the gains ``k1, k2, k3 > 0`` of (3.32).

    Parameters
    ----------
    gains : sequence of float, shape (3,)
        ``k1, k2, k3`` in the sign convention of (3.32), ``v_t = -(k1 xi1 + k2 xi2 +
        k3 xi3)``.

    Returns
    -------
    ndarray, shape (3, 3)
        ``[[0, 1, 0], [0, 0, 1], [-k1, -k2, -k3]]``.
    """
    k1, k2, k3 = (float(k) for k in gains)
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-k1, -k2, -k3]])


@dataclass(frozen=True, eq=False)
class LemmaConstants:
    """The constants of Lemma 3.6.1 for ``V = xi^T P xi``, ``P A + A^T P = -I``.

    Attributes
    ----------
    A, P : ndarray, shape (3, 3)
        The closed-loop matrix (3.35) and the solution of the Lyapunov equation.
    residual : float
        ``max |P A + A^T P + I|``, the check of the solution.
    c1, c2, c3, c4 : float
        ``lambda_min(P)``, ``lambda_max(P)``, 1 and ``2 lambda_max(P)`` (3.36).
    """

    A: np.ndarray
    P: np.ndarray
    residual: float
    c1: float
    c2: float
    c3: float
    c4: float

    def admissible(self, r: float, theta: float = DEFAULT_THETA) -> float:
        """Return the bound (3.37) on ``|p|``: ``c3/c4 sqrt(c1/c2) theta r``."""
        return self.c3 / self.c4 * math.sqrt(self.c1 / self.c2) * theta * r

    def ultimate_bound(self, delta_tilde: float, theta: float = DEFAULT_THETA) -> float:
        """Return ``b = c4/c3 sqrt(c2/c1) delta_tilde / theta`` of (3.40)."""
        return self.c4 / self.c3 * math.sqrt(self.c2 / self.c1) * delta_tilde / theta

    def initial_radius(self, r: float) -> float:
        """Return ``sqrt(c1/c2) r``: the lemma's starts satisfy ``|xi(t0)| <`` this."""
        return math.sqrt(self.c1 / self.c2) * r

    @property
    def overshoot(self) -> float:
        """``k = sqrt(c2/c1)`` of (3.38), (3.40) (the thesis prints ``sqrt(c2/c2)``)."""
        return math.sqrt(self.c2 / self.c1)

    def rate(self, theta: float = DEFAULT_THETA) -> float:
        """``gamma = (1 - theta) c3 / (2 c2)`` of (3.40)."""
        return (1.0 - theta) * self.c3 / (2.0 * self.c2)


def lemma_constants(gains: Sequence[float]) -> LemmaConstants:
    """Solve ``P A + A^T P = -I`` with python-control and return the lemma's constants.

    ``control.lyap(A, Q)`` solves ``A X + X A^T + Q = 0``; with ``A^T`` in
    the place of ``A`` that is ``A^T X + X A + Q = 0``, the thesis's equation
    for ``Q = I``.

    Parameters
    ----------
    gains : sequence of float, shape (3,)
        ``k1, k2, k3 > 0`` of (3.32); they must make ``A`` Hurwitz.

    Returns
    -------
    LemmaConstants

    Raises
    ------
    ValueError
        If ``A`` is not Hurwitz (then ``P`` is not positive definite).
    """
    import control  # heavy; only the study needs it

    a = transversal_matrix(gains)
    if not np.all(np.linalg.eigvals(a).real < 0.0):
        raise ValueError(f"gains {list(gains)}: A of (3.35) is not Hurwitz")
    p = np.asarray(control.lyap(a.T, np.eye(3)), dtype=float)
    p = 0.5 * (p + p.T)
    residual = float(np.max(np.abs(p @ a + a.T @ p + np.eye(3))))
    eigenvalues = np.linalg.eigvalsh(p)
    if eigenvalues[0] <= 0.0:
        raise ValueError(f"gains {list(gains)}: P is not positive definite ({eigenvalues})")
    return LemmaConstants(a, p, residual, float(eigenvalues[0]), float(eigenvalues[-1]), 1.0,
                          2.0 * float(eigenvalues[-1]))


# ------------------------------------------------------ the perturbation (3.34)

@dataclass(frozen=True)
class Perturbation:
    """The perturbed transversal dynamics of the car under a wheelbase error, symbolically.

    Attributes
    ----------
    states : tuple of sympy.Symbol
        ``x, y, theta, phi`` (and ``zeta1, zeta2`` for the dynamic law).
    v, l, delta : sympy.Symbol
        The nominal speed (``v + zeta1`` is the speed of the dynamic law), the model's
        wheelbase and the error: the robot's wheelbase is ``l + delta``.
    s : sympy.Expr
        The implicit form ``s(x, y)``.
    xi : tuple of sympy.Expr, shape (3,)
        The controller's chain ``alpha, L_f alpha, L_f^2 alpha`` (model ``l``).
    lf3, lg : sympy.Expr
        ``L_f^3 alpha`` and ``L_g L_f^2 alpha`` of the model (the steering-rate column).
    psi, varsigma : sympy.Expr
        ``(L_f' - L_f) xi2`` and ``(L_f' - L_f) xi3`` of (3.34).
    first : sympy.Expr
        ``(L_f' - L_f) xi1``: identically 0 (the position's rate does not involve the
        wheelbase).
    epsilon : sympy.Expr
        ``speed * tan(phi) (1/(l + delta) - 1/l)``, the error of ``theta'``.
    dynamic : bool
        Whether the chain is the dynamic law's (speed ``v + zeta1``, ``zeta1' = zeta2``).
    """

    states: tuple[sympy.Symbol, ...]
    v: sympy.Symbol
    l: sympy.Symbol
    delta: sympy.Symbol
    s: sympy.Expr
    xi: tuple[sympy.Expr, sympy.Expr, sympy.Expr]
    lf3: sympy.Expr
    lg: sympy.Expr
    psi: sympy.Expr
    varsigma: sympy.Expr
    first: sympy.Expr
    epsilon: sympy.Expr
    dynamic: bool = False


@functools.lru_cache(maxsize=16)
def derive_perturbation(implicit: str | sympy.Expr, dynamic: bool = False) -> Perturbation:
    """Derive ``psi`` and ``varsigma`` of (3.34) for the path ``s(x, y) = 0``.

    The model's drift and the robot's are the car's speed column (``plants.car``,
    as the laws derive them) times the speed, with wheelbase ``l`` and ``l + delta``;
    the chain is :func:`pathfollow.controllers.lie.lie_chain` of ``s`` along the
    model's drift, as :class:`~pathfollow.controllers.tfl.CarTFL` and
    :class:`~pathfollow.controllers.dtfl.CarDTFL` derive it.

    Parameters
    ----------
    implicit : str or sympy.Expr
        ``s(x, y)``, e.g. ``"y - cos(x)"`` or ``"x**2 + y**2 - 1"``.
    dynamic : bool
        False: the fixed-speed law (3.29)-(3.32), speed ``v``. True: the dynamic
        extension of the car (3.5), speed ``v + zeta1`` with ``zeta1' = zeta2``,
        ``zeta2' = u1`` (``u1`` does not move ``xi1, xi2``, and its column is the same in
        both models).

    Returns
    -------
    Perturbation
        Cached: the same arguments return the same (immutable) derivation.
    """
    x, y, theta, phi = sympy.symbols("x y theta phi", real=True)
    v, l, delta = sympy.symbols("v l delta", positive=True)
    s = parse_expression(implicit, ["x", "y"], what="path_implicit") \
        if isinstance(implicit, str) else sympy.sympify(implicit)
    s = s.xreplace({sympy.Symbol("x", real=True): x, sympy.Symbol("y", real=True): y})
    if not isinstance(s, sympy.Expr):  # an equation or a tuple has no Lie derivative
        raise TypeError(f"implicit: {implicit!r} is not an expression s(x, y)")
    states: list[sympy.Symbol] = [x, y, theta, phi]
    speed: sympy.Expr = v
    extension: list[sympy.Expr] = []
    if dynamic:
        zeta1, zeta2 = sympy.symbols("zeta1 zeta2", real=True)
        states += [zeta1, zeta2]
        speed = v + zeta1
        extension = [zeta2, sympy.S.Zero]
    plant_state = states[:4]
    model_column, steering = car_columns(plant_state, {"wheelbase": l}, sympy)
    true_column, _ = car_columns(plant_state, {"wheelbase": l + delta}, sympy)
    f = [speed * c for c in model_column] + extension
    f_true = [speed * c for c in true_column] + extension
    g = list(steering) + [0] * len(extension)
    xi = lie_chain(s, f, states, 3)
    lf3 = lie_derivative(xi[2], f, states)
    lg = lie_derivative(xi[2], g, states)

    def difference(expr: sympy.Expr) -> sympy.Expr:
        # sympy.factor is unannotated (pyright infers Basic): an Expr factors to an Expr
        return cast(sympy.Expr, sympy.factor(sympy.expand(lie_derivative(expr, f_true, states)
                                                          - lie_derivative(expr, f, states))))

    epsilon = speed * sympy.tan(phi) * (1 / (l + delta) - 1 / l)
    return Perturbation(tuple(states), v, l, delta, s, (xi[0], xi[1], xi[2]), lf3, lg,
                        difference(xi[1]), difference(xi[2]), difference(xi[0]), epsilon,
                        dynamic)


@dataclass(frozen=True, eq=False)
class CompiledPerturbation:
    """Numeric (NumPy-vectorized) functions of a :class:`Perturbation`.

    Every function takes the state columns first (``x, y, theta, phi`` and, for the
    dynamic law, ``zeta1, zeta2``), then ``v, l`` (and ``delta`` for ``p``).

    Attributes
    ----------
    perturbation : Perturbation
    xi : callable
        ``xi(*state, v, l) -> (xi1, xi2, xi3)``.
    p : callable
        ``p(*state, v, l, delta) -> (psi, varsigma)``.
    s, grad : callable
        ``s(x, y)`` and ``(s_x, s_y)(x, y)``.
    xi3_affine : callable
        ``(a, b)(*state, v, l)`` with ``xi3 = a + b tan(phi)`` (``a`` without ``phi``).
    """

    perturbation: Perturbation
    xi: Callable[..., Any]
    p: Callable[..., Any]
    s: Callable[..., Any]
    grad: Callable[..., Any]
    xi3_affine: Callable[..., Any]


def compile_perturbation(perturbation: Perturbation) -> CompiledPerturbation:
    """Lambdify a :class:`Perturbation` with NumPy (vectorized over the states)."""
    pt = perturbation
    x, y, _, phi = pt.states[:4]
    args = [*pt.states, pt.v, pt.l]
    tan_phi = sympy.Symbol("tan_phi", real=True)
    xi3 = pt.xi[2].xreplace({sympy.tan(phi): tan_phi})
    if phi in xi3.free_symbols:  # the chain holds phi only through theta' = v tan(phi) / l
        raise ValueError("xi3 is not affine in tan(phi)")
    a = xi3.subs(tan_phi, 0)
    b = sympy.diff(xi3, tan_phi)
    return CompiledPerturbation(
        pt,
        sympy.lambdify(args, list(pt.xi), "numpy"),
        sympy.lambdify([*args, pt.delta], [pt.psi, pt.varsigma], "numpy"),
        sympy.lambdify([x, y], pt.s, "numpy"),
        sympy.lambdify([x, y], [sympy.diff(pt.s, x), sympy.diff(pt.s, y)], "numpy"),
        sympy.lambdify(args, [a, b], "numpy"),
    )


def _broadcast(values: Sequence[Any], n: int) -> list[np.ndarray]:
    """Each value as an array of length ``n`` (lambdify returns constants as scalars)."""
    return [np.broadcast_to(np.asarray(value, dtype=float), (n,)) for value in values]


def sphere_directions(count: int = 100) -> np.ndarray:
    """Return ``count`` nearly uniform unit vectors in R^3 (a Fibonacci lattice), plus the
    six axis directions."""
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    ring = np.sqrt(1.0 - z ** 2)
    angle = math.pi * (1.0 + math.sqrt(5.0)) * k
    lattice = np.column_stack([ring * np.cos(angle), ring * np.sin(angle), z])
    return np.vstack([lattice, np.eye(3), -np.eye(3)])


@dataclass(frozen=True, eq=False)
class Tube:
    """States whose transversal states ``xi`` fill a ball ``|xi| <= r`` along a path.

    Attributes
    ----------
    r : float
        The ball's radius.
    xi : ndarray, shape (n, 3)
        The requested transversal states (each sample of the ball at each path point).
    states : ndarray, shape (n, 4) or (n, 6)
        ``x, y, theta, phi`` (and ``zeta1 = 0, zeta2``) with ``xi(states) = xi``; NaN
        where there is none.
    valid : ndarray of bool, shape (n,)
        Where the inversion succeeded.
    reason : str or None
        Why some point has no state (the ball leaves the region where ``xi`` is a
        coordinate), else None.
    """

    r: float
    xi: np.ndarray
    states: np.ndarray
    valid: np.ndarray
    reason: str | None

    @property
    def regular(self) -> bool:
        """Whether every point of the ball has its state (the lemma's ``D`` is valid)."""
        return bool(np.all(self.valid))


def tube_states(compiled: CompiledPerturbation, points: np.ndarray, r: float, speed: float,
                l: float, travel: int, *, directions: np.ndarray | None = None,
                fractions: Sequence[float] = (0.0, 1 / 3, 2 / 3, 1.0), zeta2: float = 0.0,
                curvature_radius: float = math.inf) -> Tube:
    """Invert ``xi = T(x)`` on the ball ``|xi| <= r`` along the path.

    For each path point ``sigma`` and each sample ``xi`` of the ball: the position is
    found on the level set ``s = xi1`` by Newton's method along ``grad s`` from
    ``sigma``; the heading from ``xi2 = v |grad s| cos(theta - beta)`` (``beta`` the
    direction of ``grad s``), ``theta = beta + travel acos(xi2 / (v |grad s|))``; the
    steering from ``xi3 = a + b tan(phi)``.

    Parameters
    ----------
    compiled : CompiledPerturbation
    points : ndarray, shape (m, 2)
        Points of the path (``s = 0``).
    r : float
        Radius of the ball in ``xi``.
    speed : float
        The speed ``v`` (the dynamic law: ``v_nominal + zeta1``).
    l : float
        The model's wheelbase.
    travel : {+1, -1}
        +1: the robot heads along ``grad s`` turned by +90 degrees where ``xi2 = 0``;
        -1: turned by -90 degrees (:func:`travel_direction`).
    directions : ndarray, shape (k, 3), optional
        Unit directions of the samples (:func:`sphere_directions` by default).
    fractions : sequence of float
        Radii of the samples as fractions of ``r``.
    zeta2 : float
        The dynamic law's ``zeta2`` (the acceleration); 0 at constant speed.
    curvature_radius : float
        Smallest radius of curvature of the path: a position farther than that from
        its path point is outside the tubular neighbourhood (no state).

    Returns
    -------
    Tube
    """
    directions = sphere_directions() if directions is None else directions
    shell = np.vstack([f * r * directions for f in fractions])
    shell = np.unique(np.round(shell, 15), axis=0)
    m, k = len(points), len(shell)
    xi = np.tile(shell, (m, 1))
    base = np.repeat(np.asarray(points, dtype=float), k, axis=0)
    n = len(xi)
    position = base.copy()
    reason = None
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for _ in range(40):  # Newton along grad s (NaN where grad s vanishes: no state)
            gx, gy = _broadcast(compiled.grad(position[:, 0], position[:, 1]), n)
            step = (xi[:, 0] - np.asarray(compiled.s(position[:, 0], position[:, 1]))) \
                / (gx ** 2 + gy ** 2)
            position = position + step[:, None] * np.column_stack([gx, gy])
        residual = np.abs(np.asarray(compiled.s(position[:, 0], position[:, 1])) - xi[:, 0])
        found = np.isfinite(residual) & (residual < 1e-9 * (1.0 + np.abs(xi[:, 0])))
        inside = np.hypot(*(position - base).T) < curvature_radius
        gx, gy = _broadcast(compiled.grad(position[:, 0], position[:, 1]), n)
        grad_norm = np.hypot(gx, gy)
        cosine = xi[:, 1] / (speed * grad_norm)
        headed = np.abs(cosine) < 1.0
        theta = np.arctan2(gy, gx) + travel * np.arccos(np.clip(cosine, -1.0, 1.0))
        zeros = np.zeros(n)
        extension = [zeros, np.full(n, zeta2)] if compiled.perturbation.dynamic else []
        a, b = _broadcast(compiled.xi3_affine(position[:, 0], position[:, 1], theta, zeros,
                                              *extension, speed, l), n)
        phi = np.arctan((xi[:, 2] - a) / b)
    valid = found & inside & headed & np.isfinite(phi)
    if not np.all(found):
        reason = "the level set s = xi1 is not reached from the path (|xi1| too large)"
    elif not np.all(inside):
        reason = "the tube leaves the tubular neighbourhood of the path"
    elif not np.all(headed):
        reason = ("|xi2| reaches v |grad s|: the heading normal to the level set, where "
                  "L_g L_f^2 alpha = 0 and xi is no coordinate")
    states = np.column_stack([position, theta, phi, *extension])
    states[~valid] = np.nan
    return Tube(float(r), xi, states, valid, reason)


def tube_supremum(compiled: CompiledPerturbation, tube: Tube, speed: float, l: float,
                  delta: float) -> float:
    """Return the largest ``|p| = |(0, psi, varsigma)|`` over the tube's valid states."""
    states = tube.states[tube.valid]
    if len(states) == 0:
        return math.nan
    psi, varsigma = _broadcast(compiled.p(*states.T, speed, l, delta), len(states))
    return float(np.max(np.hypot(psi, varsigma)))


def regular_radius(make_tube: Callable[[float], Tube], high: float = 4.0,
                   iterations: int = 30) -> float:
    """Return the largest ``r`` (bisection, to about ``high / 2**iterations``) whose tube
    is regular, 0 if none."""
    if make_tube(high).regular:
        return high
    lo, hi = 0.0, high
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if make_tube(mid).regular else (lo, mid)
    return lo


@dataclass(frozen=True)
class LemmaVerdict:
    """What Lemma 3.6.1 says for one wheelbase error.

    Attributes
    ----------
    delta : float
        The wheelbase error.
    theta : float
        The lemma's ``theta``.
    on_path : float
        ``max |p|`` on the path itself (``xi = 0``): the perturbation does not vanish.
    r : float or None
        The radius of ``D``: the smallest of the grid for which (3.37) holds (``b`` grows
        with ``delta_tilde``, hence with ``r``); if none, the one where (3.37) came
        closest; None without a regular tube.
    delta_tilde : float
        ``sup |p|`` over the tube of radius ``r``.
    admissible : float
        The right-hand side of (3.37) at that radius.
    b : float or None
        The ultimate bound (3.40), if the lemma applies.
    applicable : bool
        Whether (3.37) holds for some ``r`` within the regular radius.
    ratio : float
        The smallest ``delta_tilde / admissible`` over the grid (< 1: applicable).
    reason : str
        Why not, or what the bound rests on.
    """

    delta: float
    theta: float
    on_path: float
    r: float | None
    delta_tilde: float
    admissible: float
    b: float | None
    applicable: bool
    ratio: float
    reason: str


def lemma_verdict(constants: LemmaConstants, delta: float, suprema: Mapping[float, float],
                  on_path: float, r_max: float, theta: float = DEFAULT_THETA) -> LemmaVerdict:
    """Apply Lemma 3.6.1 for one ``delta``, given ``sup |p|`` on tubes of several radii.

    Parameters
    ----------
    constants : LemmaConstants
    delta : float
        The wheelbase error.
    suprema : mapping of float to float
        ``r -> sup |p|`` over the tube of radius ``r`` (radii up to ``r_max``).
    on_path : float
        ``max |p|`` at ``xi = 0``.
    r_max : float
        The largest radius whose tube is regular.
    theta : float
        The lemma's ``theta`` in (0, 1).

    Returns
    -------
    LemmaVerdict
    """
    if delta == 0.0 or on_path == 0.0 and all(v == 0.0 for v in suprema.values()):
        return LemmaVerdict(delta, theta, 0.0, 0.0, 0.0, 0.0, 0.0, True, 0.0,
                            "no perturbation: the manifold is invariant, b = 0")
    radii = sorted(r for r in suprema if 0.0 < r <= r_max and math.isfinite(suprema[r]))
    if not radii:
        return LemmaVerdict(delta, theta, on_path, None, math.nan, math.nan, None, False,
                            math.inf, "no regular tube: D is empty")
    ratios = {r: suprema[r] / constants.admissible(r, theta) for r in radii}
    best = min(radii, key=lambda r: ratios[r])
    holding = [r for r in radii if ratios[r] < 1.0]
    if holding:
        r = holding[0]
        delta_tilde = suprema[r]
        return LemmaVerdict(delta, theta, on_path, float(r), delta_tilde,
                            constants.admissible(r, theta),
                            constants.ultimate_bound(delta_tilde, theta), True, ratios[best],
                            f"(3.37) holds on |xi| < {r:.3g}")
    return LemmaVerdict(delta, theta, on_path, float(best), suprema[best],
                        constants.admissible(best, theta), None, False, ratios[best],
                        f"(3.37) fails for every r <= {r_max:.3g} (the regular radius): "
                        f"sup |p| is at least {ratios[best]:.3g} times the admissible bound "
                        f"(closest at r = {best:.3g})")


def critical_delta(constants: LemmaConstants, unit_suprema: Mapping[float, float], l: float,
                   r_max: float, theta: float = DEFAULT_THETA) -> float:
    """Return the largest ``delta > 0`` for which (3.37) holds on some regular tube.

    Uses ``p = (delta / (l + delta)) q`` with ``q`` independent of ``delta``
    (:data:`Perturbation.epsilon`): ``unit_suprema`` are ``r -> sup |q|``, the suprema
    of ``|p|`` for ``delta / (l + delta) = 1``.
    """
    ratio = max((constants.admissible(r, theta) / q for r, q in unit_suprema.items()
                 if 0.0 < r <= r_max and q > 0.0), default=0.0)
    return math.inf if ratio >= 1.0 else ratio * l / (1.0 - ratio)


# ------------------------------------------------------------ the steady circle

@dataclass(frozen=True)
class CircleSteadyState:
    """The steady state of ``CarTFL`` on the unit circle with a wheelbase error.

    Attributes
    ----------
    radius : float
        ``R``, the radius of the circle the robot drives (about the origin).
    offset : float
        ``d = R - 1``, the steady path error (signed: > 0 outside).
    phi : float
        The steady steering, ``atan((l + delta) / R)`` (sign of the travel).
    xi : tuple of float
        What the controller computes there: ``(R^2 - 1, 0, -2 v^2 delta / l)``.
    saturated : bool
        Whether the bounded approach (policy 1) holds ``xi1`` at its limit.
    """

    radius: float
    offset: float
    phi: float
    xi: tuple[float, float, float]
    saturated: bool


def circle_steady_state(k1: float, k2: float, k3: float, v: float, l: float, delta: float,
                        max_approach: float | None = 0.8) -> CircleSteadyState:
    """Return the closed-form steady state on the unit circle.

    ``R = sqrt(1 + 2 k3 v^2 delta / (k1 l))`` (the thesis's law (3.32)); with the
    bounded approach of the implemented law (``max_approach``, None: without it),
    where ``R^2 - 1 > c 2 R``, ``c = max_approach |v| k2 / k1``, the limit holds ``xi1``
    and ``R = k3 |v| delta / (max_approach k2 l)``. For ``delta < 0`` the branch
    continuous from ``delta = 0``; it ends where ``R^2 - 1`` reaches ``-c 2 R`` (with the
    bounded approach) or 0 (without).

    Parameters
    ----------
    k1, k2, k3 : float
        The gains of (3.32), positive.
    v : float
        The speed (either direction).
    l : float
        The controller's model wheelbase.
    delta : float
        The error: the robot's wheelbase is ``l + delta > 0``.
    max_approach : float or None
        The law's ``max_approach`` parameter (default 0.8), or None for the thesis's law.

    Returns
    -------
    CircleSteadyState

    Raises
    ------
    ValueError
        If no steady circle exists (``R^2 <= 0``).
    """
    target = 2.0 * k3 * v * v * delta / (k1 * l)  # = R^2 - 1 unsaturated
    square = 1.0 + target
    if square <= 0.0:
        raise ValueError(f"delta = {delta:g}: no steady circle (R^2 = {square:g})")
    radius = math.sqrt(square)
    saturated = False
    if max_approach is not None:
        c = max_approach * abs(v) * k2 / k1
        if square - 1.0 > 2.0 * c * radius:  # beyond the limit outside the circle
            radius = k3 * abs(v) * delta / (max_approach * k2 * l)
            saturated = True
        elif square - 1.0 < -2.0 * c * radius:  # inside: k1 sat(xi1) >= -2 c k1 R- bounds it
            raise ValueError(f"delta = {delta:g}: the bounded approach leaves no steady "
                             f"circle near the path (R^2 - 1 = {square - 1.0:g} is below the "
                             f"limit -{2.0 * c * radius:g})")
    phi = math.atan((l + delta) / radius)
    return CircleSteadyState(radius, radius - 1.0, phi,
                             (radius * radius - 1.0, 0.0, -2.0 * v * v * delta / l), saturated)


def derive_circle_steady_state() -> dict[str, sympy.Expr]:
    """Derive the steady circle symbolically (SymPy) from the controller's chain.

    At the state ``(R cos a, R sin a, a + pi/2, atan((l + delta) / R))`` (counterclockwise
    on the circle of radius ``R`` about the origin, steering for the true curvature
    ``1/R``) the model's ``xi1, xi2, xi3, L_f^3 alpha`` are evaluated; ``omega = 0``
    (3.32) is solved for ``R``.

    Returns
    -------
    dict
        ``xi1, xi2, xi3, lf3`` (expressions in ``R, v, l, delta``), ``omega_numerator``
        ``= -L_f^3 alpha - k1 xi1 - k2 xi2 - k3 xi3`` and ``R`` (the positive root, in
        ``k1, k3, v, l, delta``), plus ``xi3_clockwise``, ``lf3_clockwise`` for the other
        direction (heading ``a - pi/2``, ``tan(phi) = -(l + delta) / R``).
    """
    pt = derive_perturbation("x**2 + y**2 - 1")
    x, y, theta, phi = pt.states
    radius, a = sympy.symbols("R a", positive=True)
    k1, k2, k3 = sympy.symbols("k1 k2 k3", positive=True)
    out: dict[str, sympy.Expr] = {}
    for suffix, heading, tan_phi in (("", a + sympy.pi / 2, (pt.l + pt.delta) / radius),
                                     ("_clockwise", a - sympy.pi / 2,
                                      -(pt.l + pt.delta) / radius)):
        # sympy types subs's rule as Mapping[Basic | complex, Basic | complex] (keys
        # invariant) and its value as Basic: substituted into an Expr, an Expr comes back.
        at: dict[sympy.Basic | complex, sympy.Basic | complex] = {
            x: radius * sympy.cos(a), y: radius * sympy.sin(a), theta: heading}
        values = [cast(sympy.Expr, sympy.simplify(e.xreplace({sympy.tan(phi): tan_phi})
                                                  .subs(at)))
                  for e in (*pt.xi, pt.lf3)]
        if not suffix:
            out.update(xi1=values[0], xi2=values[1], xi3=values[2], lf3=values[3])
        else:
            out.update(xi3_clockwise=values[2], lf3_clockwise=values[3])
    numerator = -out["lf3"] - k1 * out["xi1"] - k2 * out["xi2"] - k3 * out["xi3"]
    out["omega_numerator"] = sympy.simplify(numerator)
    roots = sympy.solve(sympy.Eq(numerator, 0), radius)  # R > 0: one root
    if len(roots) != 1:
        raise ArithmeticError(f"omega = 0 has the roots {roots} in R > 0")
    out["R"] = sympy.simplify(roots[0])
    return out


Omega = Callable[[Sequence[float] | np.ndarray], float]
"""A steering-rate law: ``omega(x, y, theta, phi)``."""


def law_omega(law: Any) -> Omega:
    """The ``omega`` output of a built law (``CarTFL``), as a function of the car's state.

    The law is evaluated as the FMU evaluates it (its bounded approach and limits
    included) at ``t = 0``.
    """
    index = [o.name for o in law.outputs].index("omega")
    return lambda state: float(law.evaluate(0.0, list(state)).values[index])


def plain_law_omega(perturbation: Perturbation, gains: Sequence[float], v: float,
                    l: float) -> Omega:
    """The thesis's law (3.32) without the implemented policies, from the symbolic chain.

    ``omega = (-L_f^3 alpha - k1 xi1 - k2 xi2 - k3 xi3) / L_g L_f^2 alpha`` with the
    model's wheelbase ``l``: no bounded approach, no rate or steering limit.

    Parameters
    ----------
    perturbation : Perturbation
        Of the fixed-speed law (``dynamic=False``).
    gains : sequence of float, shape (3,)
        ``k1, k2, k3 > 0``.
    v, l : float
        The speed and the model's wheelbase.
    """
    pt = perturbation
    if pt.dynamic:
        raise ValueError("the plain law is the fixed-speed one (3.32)")
    k1, k2, k3 = (float(k) for k in gains)
    numerator = -pt.lf3 - k1 * pt.xi[0] - k2 * pt.xi[1] - k3 * pt.xi[2]
    function = sympy.lambdify([*pt.states, pt.v, pt.l], numerator / pt.lg, "math")
    return lambda state: float(function(*state, v, l))


def _reduced_field(omega: Omega, v: float, wheelbase: float
                   ) -> Callable[[np.ndarray], np.ndarray]:
    """The true closed loop on the circle in ``(rho, psi, phi)``.

    The robot at ``(rho, 0)`` heading ``pi/2 + psi`` (by the rotational symmetry of
    the circle the angle about the origin does not matter): ``rho' = -v sin(psi)``,
    ``psi' = v tan(phi) / wheelbase - v cos(psi) / rho``, ``phi' = omega``.
    """
    def field(z: np.ndarray) -> np.ndarray:
        rho, psi, phi = (float(c) for c in z)
        rate = omega((rho, 0.0, math.pi / 2 + psi, phi))
        return np.array([-v * math.sin(psi),
                         v * math.tan(phi) / wheelbase - v * math.cos(psi) / rho, rate])

    return field


def circle_steady_state_numeric(omega: Omega, wheelbase: float,
                                bracket: tuple[float, float] = (1e-3, 200.0)) -> float:
    """Solve the steady circle directly from a law's ``omega`` (no closed form).

    On a circle of radius ``rho`` about the origin, heading along it
    (counterclockwise) and steering for its curvature with the robot's wheelbase,
    ``tan(phi) = wheelbase / rho``, the law's ``omega`` must vanish; the root in
    ``rho`` is found by Brent's method (``scipy.optimize.brentq``) from a sign change
    on a grid of ``bracket``.

    Parameters
    ----------
    omega : callable
        The law (:func:`law_omega` of a ``CarTFL`` on the unit circle, or
        :func:`plain_law_omega`).
    wheelbase : float
        The robot's true wheelbase ``l + delta``.
    bracket : tuple of float
        Where to look for the radius.

    Returns
    -------
    float
        The radius ``R`` nearest 1 with ``omega = 0``.

    Raises
    ------
    ValueError
        If ``omega`` changes sign nowhere in ``bracket``.
    """
    from scipy.optimize import brentq

    def rate(rho: float) -> float:
        return omega((rho, 0.0, math.pi / 2, math.atan(wheelbase / rho)))

    grid = np.geomspace(*bracket, 400)
    values = [rate(r) for r in grid]
    roots: list[float] = []
    for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:]):
        if fa == 0.0 or fa * fb < 0.0:
            # scipy's brentq is unannotated: pyright infers its result from both of its
            # returns (without full_output, the root alone), rtol's type from its default.
            root = brentq(rate, a, b, xtol=1e-15,
                          rtol=1e-15)  # pyright: ignore[reportArgumentType]  # float64 default
            roots.append(cast(float, root))
    if not roots:
        raise ValueError(f"no steady circle for wheelbase {wheelbase:g} in {bracket}")
    return min(roots, key=lambda r: abs(r - 1.0))


def circle_linearization(omega: Omega, wheelbase: float, radius: float, v: float = 1.0,
                         step: float = 1e-6) -> NDArray[np.inexact[Any]]:
    """Return the eigenvalues of the true closed loop linearized at the steady circle.

    Central differences of the field of :func:`_reduced_field` (continuous time, no
    sampling) at ``(R, 0, atan(wheelbase / R))``. All real parts negative: the steady
    circle is locally exponentially stable.

    Parameters
    ----------
    omega : callable
        The law, as for :func:`circle_steady_state_numeric`.
    wheelbase : float
        The robot's wheelbase ``l + delta``.
    radius : float
        The steady circle's radius.
    v : float
        The speed.
    step : float
        The difference step.

    Returns
    -------
    ndarray, shape (3,)
        The eigenvalues, complex (real when every one is, as :func:`numpy.linalg.eigvals`
        returns them).
    """
    field = _reduced_field(omega, v, wheelbase)
    z0 = np.array([radius, 0.0, math.atan(wheelbase / radius)])
    jacobian = np.empty((3, 3))
    for j in range(3):
        dz = np.zeros(3)
        dz[j] = step
        jacobian[:, j] = (field(z0 + dz) - field(z0 - dz)) / (2.0 * step)
    return np.linalg.eigvals(jacobian)


def stability_limit(omega: Omega, l: float, low: float, high: float, v: float = 1.0,
                    iterations: int = 40) -> float:
    """Return the ``delta`` in ``[low, high]`` where the steady circle loses stability.

    Bisection on the sign of the largest real part of :func:`circle_linearization`
    (stable at ``low``, unstable at ``high``; NaN if not so).
    """
    def unstable(delta: float) -> bool:
        radius = circle_steady_state_numeric(omega, l + delta)
        return max(circle_linearization(omega, l + delta, radius, v).real) > 0.0

    if unstable(low) or not unstable(high):
        return math.nan
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        low, high = (low, mid) if unstable(mid) else (mid, high)
    return 0.5 * (low + high)


@dataclass(frozen=True, eq=False)
class PlainRun:
    """A continuous-time run of the plain law (3.32) on the robot with wheelbase
    ``l + delta``.

    Attributes
    ----------
    wheelbase : float
        The robot's wheelbase ``l + delta``.
    t : ndarray, shape (n,)
    states : ndarray, shape (n, 4)
        ``x, y, theta, phi``.
    stopped : str or None
        Why it ended before ``t_end`` (the steering reached the car model's singularity
        ``|phi| = pi/2``, or the integrator failed), else None.
    """

    wheelbase: float
    t: np.ndarray
    states: np.ndarray
    stopped: str | None


def run_plain_law(omega: Omega, wheelbase: float, v: float, start: Sequence[float],
                  t_end: float, phi_margin: float = 1e-3) -> PlainRun:
    """Integrate the car (true ``wheelbase``) under a law in continuous time (``solve_ivp``).

    The thesis's simulation without our sampling, command limits or bounded approach:
    ``omega`` from :func:`plain_law_omega`. The run ends where ``|phi|`` reaches
    ``pi/2 - phi_margin`` (``tan(phi)`` and the law's chain blow up there).

    Parameters
    ----------
    omega : callable
        The law.
    wheelbase : float
        The robot's wheelbase ``l + delta``.
    v : float
        The speed.
    start : sequence of float, shape (4,)
        ``x, y, theta, phi`` at ``t = 0``.
    t_end : float
        The stop time [s].
    phi_margin : float
        Distance from ``pi/2`` at which the run is stopped.

    Returns
    -------
    PlainRun
    """
    from scipy.integrate import solve_ivp

    def rhs(_t: float, z: np.ndarray) -> list[float]:
        return [v * math.cos(z[2]), v * math.sin(z[2]), v * math.tan(z[3]) / wheelbase,
                omega(z)]

    def singular(_t: float, z: np.ndarray) -> float:
        return math.pi / 2 - phi_margin - abs(z[3])

    singular.terminal = True
    solution = solve_ivp(rhs, (0.0, t_end), list(start), method="LSODA", rtol=1e-9,
                         atol=1e-11, max_step=0.05, events=singular)
    stopped = None
    if solution.status == 1:
        stopped = f"|phi| reached pi/2 - {phi_margin:g} at t = {solution.t[-1]:.3g} s"
    elif solution.status < 0:
        stopped = f"integration failed at t = {solution.t[-1]:.3g} s: {solution.message}"
    return PlainRun(wheelbase, solution.t, solution.y.T, stopped)


# ------------------------------------------------------------------------- runs

@dataclass(eq=False)
class DeltaRun:
    """One co-simulation with a wheelbase error and its figures.

    Attributes
    ----------
    scenario : str
        The scenario (or ``.ssd``/``.ssp``) run.
    delta : float
        The wheelbase error: ``plant.wheelbase = model_wheelbase + delta``.
    model_wheelbase : float
        The controller's ``wheelbase``.
    settle_time : float
        Start of the window the figures after settling are taken over [s] (the middle of
        the rows a run that ended before it has).
    result : SimulationResult or None
        The recorded run (None if it could not start, or was not kept).
    metrics : Metrics or None
        :func:`pathfollow.metrics.compute_metrics` over the same window.
    xi_max : float
        ``max |xi|`` (Euclidean norm of the controller's ``xi1..xi3``) after settling.
    xi_max_components : tuple of float
        ``max |xi_i|`` after settling.
    offset_mean, offset_spread : float
        Mean and ``max - min`` of the path error over the last 10 % of the run.
    xi_start : float
        ``|xi(t0)|`` at the first recorded time.
    end_time : float
        Last recorded time [s].
    stopped : str or None
        Why the run ended before its stop time (a non-finite state, a Discard, an
        error), else None.
    steering_limited : bool
        Whether the law's steering limit acted (logged) during the run.
    mean_speed : float or None
        Mean ``|eta2|`` after settling (laws with a speed reference), and
    mean_reference : float or None
        the mean ``|speed_ref|`` there.
    status : str
        ``converged`` (path error < 1e-3 after settling), ``bounded``, ``growing``
        (the largest error in the second half of the settled window more than 1.1 times
        that of the first, plus 1 mm), ``stalled`` (less than half the reference speed
        after settling), ``stopped early``, ``non-finite`` or ``failed``.
    notes : list of str
        Warnings the FMUs logged (first of each kind), and what went wrong.
    """

    scenario: str
    delta: float
    model_wheelbase: float
    settle_time: float
    result: SimulationResult | None = None
    metrics: Metrics | None = None
    xi_max: float = math.nan
    xi_max_components: tuple[float, ...] = ()
    offset_mean: float = math.nan
    offset_spread: float = math.nan
    xi_start: float = math.nan
    end_time: float = math.nan
    stopped: str | None = None
    steering_limited: bool = False
    mean_speed: float | None = None
    mean_reference: float | None = None
    status: str = "failed"
    notes: list[str] = field(default_factory=list)

    @property
    def path_error_max(self) -> float:
        """Largest path error after settling [m] (NaN without metrics)."""
        return self.metrics.path_error_max if self.metrics is not None else math.nan

    def row(self) -> dict[str, Any]:
        """The run's figures as one flat record (a sweep's table row)."""
        m = self.metrics
        return {"scenario": self.scenario, "delta": self.delta,
                "model_wheelbase": self.model_wheelbase, "settle_time": self.settle_time,
                "status": self.status, "end_time": self.end_time, "stopped": self.stopped,
                "xi_max": self.xi_max, "path_error_max": self.path_error_max,
                "path_error_rms": m.path_error_rms if m else math.nan,
                "offset_mean": self.offset_mean, "offset_spread": self.offset_spread,
                "xi_start": self.xi_start,
                "speed_error_max": m.speed_error_max if m else None,
                "speed_error_rms": m.speed_error_rms if m else None,
                "mean_speed": self.mean_speed, "mean_reference": self.mean_reference,
                "max_abs_omega": m.max_abs_omega if m else math.nan,
                "steering_limited": self.steering_limited, "notes": "; ".join(self.notes)}


def delta_overrides(delta: float, model_wheelbase: float) -> dict[tuple[str, str], float]:
    """The ``--set`` values of one run: ``plant.wheelbase = model_wheelbase + delta``.

    The controller's ``wheelbase`` (its model) is left as the scenario has it.
    """
    true = model_wheelbase + delta
    if not (math.isfinite(true) and true > 0.0):
        raise ValueError(f"delta = {delta:g}: the robot's wheelbase {true:g} must be positive")
    return {("plant", "wheelbase"): true}


def summarize_run(run: DeltaRun, path: Path,
                  speed_ref: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
                  ) -> DeltaRun:
    """Fill a run's figures from its ``result`` (in place; returns the run).

    A run that ended early (``result.error``) is summarized over the rows it has; one
    with no rows is ``failed``.
    """
    result = run.result
    if result is None or len(result.rows) == 0:
        run.status = "failed"
        return run
    t = result.column("time")
    run.end_time = float(t[-1])
    run.stopped = one_line(result.error) if result.error else None
    px, py = result.column("plant.px"), result.column("plant.py")
    closest = closest_points(path, px, py)
    if not run.settle_time < t[-1]:  # ended before settling: the second half of what it has
        run.settle_time = float(t[0] + 0.5 * (t[-1] - t[0]))
    settle = run.settle_time
    run.metrics = compute_metrics(t, px, py, result.column("controller.v"),
                                  result.column("controller.omega"), path, speed_ref=speed_ref,
                                  settle_time=settle, closest=closest)
    xi = np.column_stack([result.column(f"controller.xi{i}") for i in (1, 2, 3)])
    window = settled(t, settle)
    norms = np.linalg.norm(xi, axis=1)
    run.xi_start = float(norms[0])
    run.xi_max = float(np.max(norms[window])) if window.any() else math.nan
    run.xi_max_components = tuple(float(v) for v in np.max(np.abs(xi[window]), axis=0)) \
        if window.any() else ()
    tail = t >= t[0] + 0.9 * (t[-1] - t[0])
    error = closest.distance
    run.offset_mean = float(np.mean(error[tail]))
    run.offset_spread = float(np.ptp(error[tail]))
    seen: set[str] = set()
    for record in result.log:
        if "steering rate limited" in record.message:
            run.steering_limited = True
        text = _TIME_PREFIX.sub("", one_line(record.message))
        if record.status != "ok" and text[:30] not in seen:  # the first of each kind
            seen.add(text[:30])
            run.notes.append(f"{record.component}: {text[:150]}")
    if speed_ref is not None and window.any():
        eta2 = path_speed(t, closest.eta1)
        run.mean_speed = float(np.nanmean(np.abs(eta2[window])))
        run.mean_reference = float(np.mean(np.abs(np.broadcast_to(
            speed_ref(t, closest.eta1), t.shape)[window])))
    # growing: the settled window's second half has the larger error
    second = window & (t >= settle + 0.5 * (t[-1] - settle))
    first = window & ~second
    late = float(np.nanmax(error[second])) if second.any() else math.nan
    early = float(np.nanmax(error[first])) if first.any() else 0.0
    if run.stopped:
        run.status = "stopped early"
    elif not np.all(np.isfinite(result.rows)):
        run.status = "non-finite"
    elif late > 1.1 * early + 1e-3:
        run.status = "growing"
    elif run.mean_speed is not None and run.mean_speed < 0.5 * (run.mean_reference or 0.0):
        run.status = "stalled"
    elif run.metrics.path_error_max < 1e-3:
        run.status = "converged"
    else:
        run.status = "bounded"
    return run


def run_deltas(scenario: str, deltas: Sequence[float], *, step_size: float = 0.01,
               stop_time: float | None = None, settle_time: float | None = None,
               build_dir: FilePath | str | None = None,
               overrides: Mapping[tuple[str, str], Any] | None = None,
               keep_results: bool = True,
               stop_requested: Callable[[], str | None] | None = None
               ) -> tuple[list[DeltaRun], Path]:
    """Run a scenario once per wheelbase error through our SSP master.

    Each run is ``ssp.master.simulate`` with ``RunOptions(overrides=...)`` setting
    ``plant.wheelbase`` to the controller's ``wheelbase`` plus ``delta``
    (:func:`delta_overrides`); a run that stops early or cannot start is recorded in
    its :class:`DeltaRun` and the next one runs.

    Parameters
    ----------
    scenario : str
        Scenario name, ``.ssd`` or ``.ssp`` with a ``plant`` (the car) and a
        ``controller`` that has ``wheelbase`` and ``xi1..xi3``.
    deltas : sequence of float
        The errors [m].
    step_size : float
        Communication step [s].
    stop_time : float, optional
        Stop time [s]; the scenario's when None.
    settle_time : float, optional
        Start of the settled window [s]; the middle of the run when None.
    build_dir : path, optional
        Where the FMUs are built on demand.
    overrides : mapping, optional
        Further ``(component, variable) -> value`` for every run.
    keep_results : bool
        Keep each run's :class:`~pathfollow.ssp.master.SimulationResult` (for plots).
    stop_requested : callable, optional
        Passed to every run's ``RunOptions``: a non-empty string ends the run there
        (recorded as stopped early), as an interrupt handler would.

    Returns
    -------
    runs : list of DeltaRun
        In the order of ``deltas``.
    path : controllers.paths.Path
        The controller's path.

    Raises
    ------
    SystemDescriptionError
        Before any run, for a system without a stop time (none given, none in its
        DefaultExperiment) or whose controller follows no path of ours.
    """
    from ..scenarios import (component_parameters, controller_path, controller_speed_ref,
                            open_target)
    from ..ssp.errors import SystemDescriptionError
    from ..ssp.master import RunOptions, simulate

    extra = dict(overrides or {})
    opened = open_target(scenario) if build_dir is None else open_target(scenario, build_dir)
    runs: list[DeltaRun] = []
    with opened as target:
        controller = component_parameters(target, "controller", extra)
        if "wheelbase" not in controller:
            raise SystemDescriptionError("the controller has no parameter wheelbase (the runs "
                                         "vary the plant's wheelbase against the controller's "
                                         "model of it)", file=target.system.file)
        model = float(controller["wheelbase"])
        path = controller_path(target, extra)
        if path is None:
            raise SystemDescriptionError("the controller follows no path of ours (the runs "
                                         "are measured by their distance to it)",
                                         file=target.system.file)
        speed_ref = controller_speed_ref(target, extra)
        experiment = target.system.default_experiment
        stop = stop_time if stop_time is not None else experiment.stop_time
        if stop is None:
            raise SystemDescriptionError("no stop time (give stop_time or a DefaultExperiment "
                                         "stopTime)", file=target.system.file)
        start = experiment.start_time or 0.0
        settle = settle_time if settle_time is not None else start + 0.5 * (stop - start)
        for delta in deltas:
            run = DeltaRun(scenario, float(delta), model, float(settle))
            try:
                options = RunOptions(step_size=step_size, stop_time=stop,
                                     overrides={**extra, **delta_overrides(delta, model)},
                                     stop_requested=stop_requested)
                run.result = simulate(target.system, target.fmus, options)
            except Exception as error:  # noqa: BLE001 - one run's failure is its row
                run.notes.append(f"{type(error).__name__}: {one_line(str(error))}")
                run.status = "failed"
                runs.append(run)
                continue
            summarize_run(run, path, speed_ref)
            if not keep_results:
                run.result = None
            runs.append(run)
    return runs, path


# ------------------------------------------------------------------- Fig. 3.9

def plot_figure_39(runs: Sequence[DeltaRun], path: Path, output: FilePath | str,
                   title: str, deltas: Sequence[float] = THESIS_DELTAS) -> FilePath:
    """Draw Fig. 3.9: per thesis delta the trajectory, ``xi`` over time and ``(xi1, xi2)``.

    One column per ``delta`` (the first run with that delta): the path and the
    robot's trajectory (top), ``xi1, xi2, xi3`` against time (middle) and the phase
    curve ``xi2`` against ``xi1`` (bottom).

    Returns
    -------
    pathlib.Path
        The PNG written.
    """
    from ..plots import agg_figure
    from ..ssp.output_files import write_figure

    chosen = [next(((r, r.result) for r in runs if r.delta == d and r.result is not None
                    and len(r.result.rows)), None) for d in deltas]
    fig = agg_figure((4.2 * len(deltas), 11))
    axes = fig.subplots(3, len(deltas), squeeze=False)
    for column, (delta, pick) in enumerate(zip(deltas, chosen)):
        top, middle, bottom = axes[:, column]
        letter = "abcdefgh"[column] if column < 8 else str(column)
        top.set_title(f"({letter}) delta = {delta:g}")
        if pick is None:
            top.text(0.5, 0.5, "no run", ha="center", transform=top.transAxes)
            continue
        run, result = pick
        t = result.column("time")
        px, py = result.column("plant.px"), result.column("plant.py")
        finite = np.isfinite(px) & np.isfinite(py)
        lo = np.array([np.min(px[finite]), np.min(py[finite])])
        hi = np.array([np.max(px[finite]), np.max(py[finite])])
        margin = max(0.1 * float(np.max(hi - lo)), 1.0)
        ls = np.linspace(path.l0, path.l1, 4000)
        curve = path.points(ls).T
        keep = ((curve[:, 0] > lo[0] - margin) & (curve[:, 0] < hi[0] + margin)
                & (curve[:, 1] > lo[1] - margin) & (curve[:, 1] < hi[1] + margin))
        shown = np.where(keep[:, None], curve, np.nan)
        top.plot(shown[:, 0], shown[:, 1], "k--", lw=1, label="path")
        top.plot(px, py, "C3", lw=1.2, label="robot (rear axle)")
        top.plot(px[:1], py[:1], "C3o", ms=4)
        top.set_aspect("equal", adjustable="datalim")
        top.set_xlabel("x [m]")
        top.set_ylabel("y [m]")
        status = run.status + (f", stopped at {run.end_time:g} s" if run.stopped else "")
        top.text(0.02, 0.02, f"{status}\nmax |xi| after {run.settle_time:g} s: {run.xi_max:.3g}"
                 f"\nmax error: {run.path_error_max:.3g} m", transform=top.transAxes,
                 fontsize=8, va="bottom", bbox=dict(fc="white", alpha=0.7, lw=0))
        for i in (1, 2, 3):
            middle.plot(t, result.column(f"controller.xi{i}"), lw=1, label=f"xi{i}")
        middle.axvline(run.settle_time, color="0.6", lw=0.8, ls=":")
        middle.set_xlabel("t [s]")
        middle.set_ylabel("xi")
        bottom.plot(result.column("controller.xi1"), result.column("controller.xi2"), lw=1)
        bottom.plot(result.column("controller.xi1")[:1], result.column("controller.xi2")[:1],
                    "o", ms=4)
        bottom.set_xlabel("xi1")
        bottom.set_ylabel("xi2")
        if column == 0:
            top.legend(fontsize=8, loc="upper right")
            middle.legend(fontsize=8, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    output = FilePath(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    return write_figure(fig, output, dpi=110)


def travel_direction(compiled: CompiledPerturbation, x: float, y: float, theta: float) -> int:
    """+1 if heading ``theta`` at ``(x, y)`` is ``grad s`` turned by +90 degrees (or
    nearer that than the opposite), else -1."""
    gx, gy = (float(g) for g in compiled.grad(x, y))
    return 1 if (-gy * math.cos(theta) + gx * math.sin(theta)) >= 0.0 else -1
