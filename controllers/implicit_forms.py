"""Implicit forms of a path: given, or derived from its parametric form.

The transverse laws need ``s`` with the path as its zero level set
(Problem 1 of thesis chapter 5) and its partial derivatives up to the
relative degree. The laws are derived once with ``s`` opaque
(:func:`controllers.lie.opaque_output`) and ask their form for the *jet*
they need: the values of ``s`` and of the partial derivatives they use,
at the output point ``(x, y)`` and, for forms built on the closest point,
its parameter ``l``. Three kinds of form:

``ExpressionForm``
    ``s`` written by the user (``path_implicit``), differentiated
    symbolically.
:func:`distance_form`
    The signed distance through the closest point,
    ``s(x, y, l) = ((x, y) - sigma(l)) . n(l)`` with ``n`` the unit left
    normal and ``l = lambda*(x, y)``: exact, no approximation, smooth in
    the whole tubular neighbourhood, ``|grad s| = 1`` (beyond the thesis).
:class:`~controllers.implicitization.PiecewiseImplicit`
    Chapter 5: each piece of a polynomial approximation of ``sigma``
    implicitized by the Sylvester resultant, the pieces blended over
    overlaps in ``l`` so that the transversal states do not jump.

:func:`controllers.path_setup.implicit_form` chooses among them from the law's
parameters.

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py`` (through the hold of path_law.c;
the forms' jets themselves are printed from SymPy):

* ``law_jet``: fmus/native/runtime/path_law.c ``law_jet_values``
"""
from __future__ import annotations

from typing import Callable, Sequence

import sympy

from .compiled import lambdify_math
from .errors import PathError, error_text
from .expressions import DerivativeBudget, differentiate
from .lie import Index, compile_with_jet, opaque_curve
from .paths import Path

__all__ = ["ImplicitForm", "ExpressionForm", "DistanceForm", "distance_form", "law_jet",
           "JetFunction"]

JetFunction = Callable[[float, float, float], tuple[float, ...]]

_EVAL_ERRORS = (ValueError, ZeroDivisionError, OverflowError, TypeError)


class ImplicitForm:
    """An implicit form ``s(x, y[, l])`` that supplies its own jet.

    Attributes
    ----------
    name : str
        What it is, for messages and logs.
    uses_projection : bool
        Whether ``s`` depends on the closest-point parameter ``l`` (then
        the law carries ``l`` as a state with its exact rate).
    """

    name: str = "implicit form"
    uses_projection: bool = False

    def jet_function(self, indices: Sequence[Index]) -> JetFunction:
        """Return ``f(x, y, l) -> values`` of the partials ``indices``.

        Derived once per form and ``indices`` (a law asks when it is set up,
        its native export again).

        Parameters
        ----------
        indices : sequence of (i, j, k)
            Orders of ``d^(i+j+k) s / dx^i dy^j dl^k``; ``k > 0`` only for
            forms that use the projection.
        """
        key: tuple[Index, ...] = tuple((i, j, k) for i, j, k in indices)
        jets = self.__dict__.setdefault("_jets", {})
        if key not in jets:
            jets[key] = self._derive_jet(key)
        return jets[key]

    def _derive_jet(self, indices: Sequence[Index]) -> JetFunction:
        """:meth:`jet_function`, derived."""
        raise NotImplementedError


class ExpressionForm(ImplicitForm):
    """A symbolic ``s(x, y)`` or ``s(x, y, l)``, differentiated by SymPy.

    Parameters
    ----------
    expr : sympy.Expr
        The form.
    x, y : sympy.Symbol
        Its point variables.
    l : sympy.Symbol, optional
        Its closest-point variable, if it has one.
    name : str
        For messages (``path_implicit`` for the user's expression).
    """

    def __init__(self, expr: sympy.Expr, x: sympy.Symbol, y: sympy.Symbol,
                 l: sympy.Symbol | None = None, name: str = "path_implicit") -> None:
        self.expr = expr
        self.variables = (x, y, l)
        self.uses_projection = l is not None
        self.name = name

    def _derive_jet(self, indices: Sequence[Index]) -> JetFunction:
        x, y, l = self.variables
        # One budget for all the partials (a user's path_implicit is hostile
        # input), each partial from the one of order one less.
        budget = DerivativeBudget(self.name)
        partials: dict[Index, sympy.Expr] = {(0, 0, 0): self.expr}

        def partial(index: Index) -> sympy.Expr:
            found = partials.get(index)
            if found is None:
                k = max(i for i, order in enumerate(index) if order)
                variable = (x, y, l)[k]
                if variable is None:
                    raise ValueError(f"{self.name} does not depend on the projection")
                i, j, m = index
                lower = (i - (k == 0), j - (k == 1), m - (k == 2))
                found = partials[index] = differentiate(partial(lower), variable,
                                                        budget=budget)
            return found
        parts = [partial(index) for index in indices]
        lam = l if l is not None else sympy.Dummy("l")
        compiled = lambdify_math([x, y, lam], parts)
        name = self.name

        def jet(px: float, py: float, pl: float) -> tuple[float, ...]:
            try:
                return compiled(px, py, pl)
            except _EVAL_ERRORS as error:
                raise PathError(f"{name}: cannot evaluate s and its derivatives at "
                                f"(x, y) = ({px:.6g}, {py:.6g}): {error_text(error)}") from None
        jet.compiled, jet.curve_order = compiled, -1  # for the native export
        return jet


class DistanceForm(ImplicitForm):
    """The signed distance to a path through its closest point.

    ``s(x, y, l) = ((x, y) - sigma(l)) . (-sigma2'(l), sigma1'(l)) / |sigma'(l)|``,
    evaluated at ``l = lambda*(x, y)``: positive to the left of the
    direction of travel. At the closest point ``ds/dl = 0``, so its
    gradient is the unit normal and the transversal states are the
    distance and its time derivatives. Derived once with sigma opaque
    (:func:`controllers.lie.opaque_curve`), so its cost does not grow with
    the path's expressions; the jet reads ``Path.curve_jet``.

    Parameters
    ----------
    path : Path
        Any regular curve (closed or open, any speed).
    """

    uses_projection = True
    name = "signed distance"

    def __init__(self, path: Path) -> None:
        self.path = path

    def _derive_jet(self, indices: Sequence[Index]) -> JetFunction:
        x, y, l = sympy.symbols("x y l", real=True)
        sigma = opaque_curve(l)
        d1 = [sympy.diff(c, l) for c in sigma]
        expr = ((x - sigma[0]) * (-d1[1]) + (y - sigma[1]) * d1[0]) / sympy.sqrt(
            d1[0] ** 2 + d1[1] ** 2)
        parts = []
        for index in indices:
            term = expr
            for variable, order in zip((x, y, l), index):
                if order:
                    term = sympy.diff(term, variable, order)
            parts.append(term)
        compiled, _, order = compile_with_jet(parts, [x, y, l], sympy.S.Zero, sigma)
        self.path.jet_function(order)  # derived now, not at the first step
        curve_jet = self.path.curve_jet

        def jet(px: float, py: float, pl: float) -> tuple[float, ...]:
            return compiled(px, py, pl, *curve_jet(pl, order))
        jet.compiled, jet.curve_order = compiled, order  # for the native export
        return jet


def distance_form(path: Path) -> DistanceForm:
    """The signed distance to ``path`` through its closest point (:class:`DistanceForm`)."""
    return DistanceForm(path)


def law_jet(form: ImplicitForm, indices: Sequence[Index], path: Path) -> JetFunction:
    """The jet function a law uses: ``form``'s, held at the ends of an open path.

    Beyond an end of an open path the closest point stays at the end while
    the law's chain still carries ``lambda`` with the rate of an interior
    closest point; the partials in ``l`` are then set to 0, so the chain is
    that of ``s(x, y, l_end)`` (for the signed distance: the distance to the
    tangent line at the end, which the robot then follows).
    """
    jet = form.jet_function(indices)
    if path.closed or not any(k for _, _, k in indices):
        return jet
    keep = [k == 0 for _, _, k in indices]
    l0, l1 = path.l0, path.l1

    def held(x: float, y: float, l: float) -> tuple[float, ...]:
        values = jet(x, y, l)
        if l0 < l < l1:
            return values
        return tuple(v if kept else 0.0 for v, kept in zip(values, keep))
    return held
