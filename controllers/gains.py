"""Gains of the linear transversal and tangential laws (python-control).

After feedback linearization the transversal and tangential subsystems are
chains of integrators (thesis 2.23, 3.16), ``z' = A z + B w`` with ``A``
the shift matrix and ``B = e_r``. A law ``w = k . z`` places the poles of
the chain; the thesis writes its gains with this sign, so stable gains are
negative (``k_i < 0``, eqs. 2.12, 2.24, 3.17, 3.18).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .errors import ParameterError

__all__ = ["integrator_chain", "gains_from_poles", "gains_from_lqr", "parse_numbers",
           "chain_poles"]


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
    import control  # heavy: only when gains are designed

    *q, r = weights
    a, b = integrator_chain(len(q))
    gain, _, _ = control.lqr(a, b, np.diag(q), np.array([[r]]))
    return [float(-k) for k in np.asarray(gain).ravel()]


def chain_poles(gains: Sequence[float]) -> np.ndarray:
    """Return the closed-loop poles of the chain under ``w = k . z``."""
    a, b = integrator_chain(len(gains))
    return np.linalg.eigvals(a + b @ np.atleast_2d(gains))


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
