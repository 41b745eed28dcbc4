"""Gains of the linear transversal and tangential laws (python-control).

After feedback linearization the transversal and tangential subsystems are
chains of integrators (thesis 2.23, 3.16), ``z' = A z + B w`` with ``A``
the shift matrix and ``B = e_r``. A law ``w = k . z`` places the poles of
the chain; the thesis writes its gains with this sign, so stable gains are
negative (``k_i < 0``, eqs. 2.12, 2.24, 3.17, 3.18).

Gains are judged on their coefficients, not on computed poles: Hurwitz
stability by Routh-Hurwitz (:func:`chain_stable`) and the bound
:data:`MAX_POLE` by Schur-Cohn (:func:`chain_poles_within`). Both are a few
products and comparisons that the native FMUs repeat operation for
operation, so a gain set gets the same verdict in both, to the bit, even
where rounding decides (at a repeated pole just inside the bound); numpy's
eigenvalues would carry their own rounding there.

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py``:

* ``chain_stable``: fmus/native/runtime/policy.c ``chain_stable``
* ``chain_poles_within``: fmus/native/runtime/policy.c ``chain_poles_within``
"""
from __future__ import annotations

import warnings
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError, one_line
from .law import LawParameter

__all__ = ["MAX_POLE", "integrator_chain", "gains_from_poles", "gains_from_lqr",
           "parse_numbers", "chain_poles", "chain_stable", "chain_poles_within", "chain_gains",
           "design_parameters"]

Poles = NDArray[np.floating] | NDArray[np.complexfloating]
"""Eigenvalues as :func:`numpy.linalg.eigvals` gives them: real dtype when all are real."""

MAX_POLE = 1e6
"""The bound on a chain's closed-loop poles, ``|p| < MAX_POLE`` [1/s].

A time constant below a microsecond is beyond any communication step these
robots are co-simulated with: the sampled law would only saturate, and the
gains (up to ``MAX_POLE ** r``) would soon overflow the command. Poles, LQR
weights and named gains that put a pole beyond it are refused at build,
with the parameter named, instead of running to a meaningless result.
The bound itself is refused. Gains, named or designed, are judged by
:func:`chain_poles_within` on their coefficients, as the native FMUs judge
them; just inside the bound that test cannot resolve a repeated pole (it
refuses poles repeated r times at ``(1 - e) MAX_POLE`` up to about e = 4e-6
for r = 2, 1e-4 for r = 3 and 6e-4 for r = 4, as the gains happen to
round), and refuses them the same way in both.
"""


def integrator_chain(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(A, B)`` of the chain of ``order`` integrators."""
    a = np.eye(order, k=1)
    b = np.zeros((order, 1))
    b[-1, 0] = 1.0
    return a, b


def gains_from_poles(poles: Sequence[float]) -> list[float]:
    """Return ``k`` with ``w = k . z`` placing the chain's poles.

    For a chain of integrators the closed loop ``A + B k`` is a companion
    matrix, so Ackermann's formula reduces to the characteristic
    polynomial: ``s^r - k_r s^{r-1} - ... - k_1 = prod (s - p_i)``. That is
    computed directly (``numpy.poly``), which equals ``control.acker`` (the
    tests check it) without importing python-control, whose import costs
    more than a second of every FMU's start-up.

    Parameters
    ----------
    poles : sequence of float, shape (r,)
        Desired closed-loop poles (repeated poles are allowed); complex
        ones must come in conjugate pairs.

    Returns
    -------
    list of float, shape (r,)
        ``k_1 .. k_r`` in the thesis's sign convention.

    Examples
    --------
    >>> gains_from_poles([-3, -3])
    [-9.0, -6.0]
    """
    coefficients = np.real_if_close(np.poly(list(poles)))  # 1, c_{r-1}, ..., c_0
    if np.iscomplexobj(coefficients):
        raise ParameterError(f"poles {list(poles)}: complex poles must come in conjugate pairs")
    return [float(-c) for c in coefficients[:0:-1]]


def gains_from_lqr(weights: Sequence[float]) -> list[float]:
    """Return ``k`` of the LQR law for ``Q = diag(q_1..q_r)``, ``R = r``.

    Parameters
    ----------
    weights : sequence of float, shape (r + 1,)
        ``q_1, ..., q_r, r`` (all positive).

    Returns
    -------
    list of float, shape (r,)
    """
    import control  # heavy: only when gains are designed (ImportError if absent)

    *q, r = weights
    a, b = integrator_chain(len(q))
    gain, _, _ = control.lqr(a, b, np.diag(q), np.array([[r]]))
    return [float(-k) for k in np.asarray(gain).ravel()]


def chain_poles(gains: Sequence[float]) -> Poles:
    """Return the closed-loop poles of the chain under ``w = k . z``."""
    a, b = integrator_chain(len(gains))
    return np.linalg.eigvals(a + b @ np.atleast_2d(gains))


def chain_stable(gains: Sequence[float]) -> bool:
    """Whether ``w = k . z`` makes the chain Hurwitz stable (Routh-Hurwitz, r <= 4).

    The test of ``s^r - k_r s^(r-1) - ... - k_1`` on its coefficients; False
    for a NaN. C twin: fmus/native/runtime/policy.c ``chain_stable``.
    """
    r = len(gains)
    a0 = -gains[0] if r > 0 else 0.0
    a1, a2, a3 = (-gains[i] if r > i else 0.0 for i in (1, 2, 3))
    if r == 1:
        return a0 > 0
    if r == 2:
        return a0 > 0 and a1 > 0
    if r == 3:
        return a0 > 0 and a1 > 0 and a2 > 0 and a2 * a1 > a0
    if r == 4:
        return (a0 > 0 and a1 > 0 and a2 > 0 and a3 > 0 and a3 * a2 > a1
                and a3 * a2 * a1 > a1 * a1 + a3 * a3 * a0)
    return False


def chain_poles_within(gains: Sequence[float], bound: float) -> bool:
    """Whether every pole of the chain under ``w = k . z`` lies in ``|s| < bound`` (r <= 4).

    The Schur-Cohn test of the characteristic polynomial scaled to the unit
    disk (``s = bound z``). Near the circle its margin is small: for a pole
    repeated ``r`` times at ``(1 - e) bound`` it is about ``e**r``, so there
    rounding decides (the same way in C). C twin:
    fmus/native/runtime/policy.c ``chain_poles_within``.
    """
    r = len(gains)
    if not 1 <= r <= 4:
        return False
    c = [0.0] * (r + 1)
    c[r] = 1.0
    scale = 1.0
    for i in range(r - 1, -1, -1):  # c_i = -k_(i+1) / bound^(r-i)
        scale *= bound
        c[i] = -gains[i] / scale
    for n in range(r, 0, -1):
        if not abs(c[0]) < abs(c[n]):
            return False
        c[:n] = [c[n] * c[i + 1] - c[0] * c[n - 1 - i] for i in range(n)]  # (c_n f - c_0 f*) / z
    return True


def parse_numbers(text: str, count: int, what: str) -> list[float]:
    """Parse ``count`` comma-separated finite numbers (no expressions)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ParameterError(f"{what}: expected {count} comma-separated numbers, "
                             f"got {text!r}") from None
    if len(values) != count or not all(np.isfinite(values)):
        raise ParameterError(f"{what}: expected {count} finite comma-separated numbers, "
                             f"got {text!r}")
    return values


def chain_gains(params: Mapping[str, Any], names: Sequence[str], kind: str, model: str,
                sign: int = +1) -> list[float]:
    """Return the gains ``k`` of a chain law ``w = k . z`` from a law's parameters.

    If the law has a ``<kind>_poles`` parameter and it is not empty, the gains
    place those poles (:func:`gains_from_poles`); else if it has a non-empty
    ``<kind>_lqr``, they are the LQR gains (:func:`gains_from_lqr`); else they
    are the named gain parameters, multiplied by ``sign`` (``-1`` for the
    sections of the thesis that write ``w = -k . z`` with ``k_i > 0``) and
    checked to stabilize the chain.

    Parameters
    ----------
    params : mapping
        The law's parameter values.
    names : sequence of str, shape (r,)
        The gain parameters of this chain, lowest order first.
    kind : str
        ``"transversal"`` or ``"tangential"`` (messages, and the names of the
        pole and LQR parameters).
    model : str
        The law's model name, for messages.
    sign : {+1, -1}
        The thesis's sign convention for the named gains.

    Returns
    -------
    list of float, shape (r,)
        ``k_1 .. k_r`` with ``w = k . z``: finite, Hurwitz, every closed-loop
        pole within ``|p| < MAX_POLE``.

    Raises
    ------
    ParameterError
        One line naming the parameter: malformed poles or weights, a pole
        at or beyond :data:`MAX_POLE`, an LQR design that fails or cannot run
        (python-control not importable), designed gains that are not finite
        or do not stabilize the chain, named gains that do not stabilize it.
    """
    order = len(names)
    poles_text = str(params.get(f"{kind}_poles", "")).strip()
    lqr_text = str(params.get(f"{kind}_lqr", "")).strip()
    if poles_text:
        what = f"{model}: {kind}_poles"
        poles = parse_numbers(poles_text, order, what)
        if any(q >= 0.0 for q in poles):
            raise ParameterError(f"{model}: {kind}_poles must be negative, got {poles}")
        fastest = max(abs(q) for q in poles)
        if fastest >= MAX_POLE:
            raise ParameterError(f"{what}: pole {-fastest:g} is too fast: the poles must lie "
                                 f"within |p| < {MAX_POLE:g} 1/s")
        # Then the gains' own verdict, which the native FMUs repeat: just inside the
        # bound, rounding in the coefficients can refuse what the poles allow.
        return _checked(gains_from_poles(poles), what)
    if lqr_text:
        what = f"{model}: {kind}_lqr"
        weights = parse_numbers(lqr_text, order + 1, what)
        if any(w <= 0.0 for w in weights):
            raise ParameterError(f"{model}: {kind}_lqr weights must be positive, got {weights}")
        try:
            with warnings.catch_warnings():  # extreme weights: scipy's casts warn, then fail
                warnings.simplefilter("ignore", RuntimeWarning)
                gains = gains_from_lqr(weights)
        except ImportError as error:
            raise ParameterError(f"{what} needs python-control, which cannot be imported "
                                 f"here ({one_line(str(error))})") from None
        except Exception as error:  # noqa: BLE001 - control and scipy raise many kinds
            raise ParameterError(f"{what}: the LQR design fails for weights {weights} "
                                 f"({type(error).__name__}: {one_line(str(error))})") from None
        return _checked(gains, what)
    given = [float(params[n]) for n in names]
    gains = [sign * k for k in given]
    listing = ", ".join(f"{n} = {k:g}" for n, k in zip(names, given))
    poles = _poles_or_none(gains)  # for the message: the verdict is on the coefficients
    if poles is None or not chain_stable(gains):
        shown = "not finite" if poles is None else np.round(poles, 4).tolist()
        raise ParameterError(f"{model}: gains {listing} do not stabilize the {kind} chain "
                             f"(poles {shown}); the thesis convention "
                             f"needs k_i {'<' if sign > 0 else '>'} 0")
    if not chain_poles_within(gains, MAX_POLE):
        raise ParameterError(f"{model}: gains {listing} put a pole of the {kind} chain at "
                             f"|p| = {np.max(np.abs(poles)):.3g}, too fast: the poles must lie "
                             f"within |p| < {MAX_POLE:g} 1/s")
    return gains


def _poles_or_none(gains: Sequence[float]) -> Poles | None:
    """The chain's closed-loop poles, or None where they cannot be computed finitely."""
    if not all(np.isfinite(gains)):
        return None
    try:
        poles = chain_poles(gains)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        return None
    return poles if np.all(np.isfinite(poles)) else None


def _checked(gains: Sequence[float], what: str) -> list[float]:
    """Return designed ``gains`` if they are finite, stabilize the chain and
    keep its poles within :data:`MAX_POLE` (as named gains are judged);
    else raise naming the design parameter.

    The optimal gains always stabilize the chain, but ``control.lqr`` for
    extreme weights returns gains that do not (``1e300, 1, 1``: poles
    +-0.71); the test on the coefficients catches that.
    """
    gains = [float(k) for k in gains]
    poles = _poles_or_none(gains)
    if poles is None:
        raise ParameterError(f"{what}: the designed gains are not finite ({gains})")
    if not (chain_stable(gains) and chain_poles_within(gains, MAX_POLE)):
        raise ParameterError(f"{what}: the designed gains {np.round(gains, 6).tolist()} put "
                             f"the chain's poles at {np.round(poles, 4).tolist()}, not in the "
                             f"left half plane within |p| < {MAX_POLE:g} 1/s")
    return gains


def design_parameters(kind: str) -> tuple[LawParameter, LawParameter]:
    """The parameters that let a user design a chain's gains (read by :func:`chain_gains`).

    Parameters
    ----------
    kind : str
        ``"transversal"`` or ``"tangential"``.

    Returns
    -------
    tuple of LawParameter
        ``<kind>_poles`` and ``<kind>_lqr``, both empty by default.
    """
    return (LawParameter(f"{kind}_poles", "String", "",
                         f"If not empty: comma-separated poles of the {kind} chain; "
                         f"overrides the {kind} gains (Ackermann, closed form)"),
            LawParameter(f"{kind}_lqr", "String", "",
                         f"If not empty (and no poles given): LQR weights q1, ..., qr, r of "
                         f"the {kind} chain (control.lqr)"))
