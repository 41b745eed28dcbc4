"""The base of every path-following law: project, chain, policy.

A path-following law is built from three things: a plant description
(:class:`~plants.model.PlantModel`: its states, vector fields, output point,
which state is the heading and which the steering angle), a path (the
``path_*`` parameters, :mod:`controllers.path_setup`) and its
parameters. What every such law does is written here once:

* **set-up**: parameter checks (from the declarations), the path and its
  implicit form, the symbolic model of the plant with the closest-point
  parameter ``lambda`` as a state (:func:`symbolic_model`), compiling the
  law's expressions with the form's jet (:meth:`PathFollowingLaw._compile`);
* **each evaluation** (:meth:`PathFollowingLaw.evaluate`): *project* the
  output point on the path (warm-started), evaluate the compiled *chain*,
  then the law's own control (:meth:`PathFollowingLaw._control`), the
  *hold* (the command to hold over the next communication step:
  :data:`HOLDS`), and the shared *policy*: escape where the law cannot be
  trusted, command limits, steering limit, and log lines once per episode.

The hold
--------
The plant holds each command over a communication step ``h``. ``hold =
zoh`` holds the law at the sample (the thesis's law, sampled). On a circle
or a line that is exact, but where the curvature varies it leaves a path
error proportional to ``h``. ``midpoint`` and ``average`` hold instead the
weighted mean of the continuous law along its own prediction of the next
step: the stages of a Runge-Kutta method (midpoint: one stage at ``h/2``;
average: the classical RK4's, weights 1/6, 1/3, 1/3, 1/6) of the closed
loop of the controller's plant model (:attr:`PathFollowingLaw.plant` with
the controller's :attr:`~PathFollowingLaw.model_params`: a mismatched model
mispredicts, honestly) and the law, where stage ``i`` is the exact flow of
that model from the sample over ``c_i h`` under the command of stage
``i - 1`` held (the extension states advance with its rates). The flows make
a path the robot follows exactly with a constant command (circle, line) a
fixed point of every stage, so invariance is kept to rounding; the held
command is second order in ``h`` (the path error falls 4x when ``h`` halves).
What is averaged: ``omega``, the rates of the law's states (DTFL's ``u1``,
which the controller itself integrates) and, for the dynamic laws, the
speed ``v = v_nominal + zeta1``. The prediction assumes the next step is as
long as the one just taken (fixed-step masters); at initialization, with no
step known, the law is held as it is. Where the law cannot be trusted over
the step (a stage escapes or its chain is not finite, a limit or the
steering limit would act at a stage, the margin is below ``margin_warn``,
the prediction fails) the step falls back to ``zoh``; the stages log
nothing and change no state (their projections are warm-started locally).
``*-delayed`` (for masters with one step of delay, Jacobi: the controller
reads ``x(t - h)`` while the plant moves under the command it issued last)
first predicts ``x(t)`` from the input under that command, then holds its
scheme from there.

A law module (``tfl.py``, ``dtfl.py``) adds only its mathematics: which
outputs it linearizes (:meth:`~PathFollowingLaw._derive`), its control
from the compiled values (:meth:`~PathFollowingLaw._control`), its
outputs and its extra parameters.

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py`` (the hold and the report; each law
family's module in C: its module's docstring):

* ``PathFollowingLaw.evaluate``: fmus/native/runtime/path_law.c ``path_law_evaluate``
* ``PathFollowingLaw._measure_at``: fmus/native/runtime/path_law.c ``law_measure_at``
* ``PathFollowingLaw._report``: fmus/native/runtime/path_law.c ``law_report``
* ``PathFollowingLaw._trusted_command``: fmus/native/runtime/path_law.c ``law_trusted_command``
* ``PathFollowingLaw._look_ahead``: fmus/native/runtime/path_law.c ``law_look_ahead``
* ``PathFollowingLaw._straighten``: fmus/native/runtime/path_law.c ``law_straighten``
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Mapping, NamedTuple, Sequence

import sympy

from ..plants.model import PlantModel
from ..plants.integrate import step_held
from .errors import ParameterError, PathError, error_text
from .implicit_forms import law_jet
from .law import (POSITIVE, ControlLaw, Evaluation, Interval, LawOutput, LawParameter,
                  symbolic_work)
from .compiled import symbolic_source
from .lie import (Index, Linearization, closest_point_rate, compile_with_jet, lie_derivative,
                  opaque_curve, opaque_output)
from .path_setup import (check_turning, form_messages, path_from_params, path_messages,
                         turning_radius)
from .policy import Alarm, CommandLimits

__all__ = ["SymbolicModel", "symbolic_model", "Command", "SymbolicChain", "PathFollowingLaw",
           "POLICY_PARAMETERS", "STEERING_PARAMETERS", "HOLD_PARAMETER", "HOLDS",
           "HOLD_TABLEAUS", "model_parameters"]

HOLDS = ("zoh", "midpoint", "average", "zoh-delayed", "midpoint-delayed", "average-delayed")
"""Values of ``hold`` (module docstring, *The hold*)."""

HOLD_TABLEAUS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "zoh": ((0.0,), (1.0,)),
    "midpoint": ((0.0, 0.5), (0.0, 1.0)),
    "average": ((0.0, 0.5, 0.5, 1.0), (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)),
}
"""Scheme -> ``(c, b)``: stage ``i`` at ``t + c_i h``, reached from the sample by the
flow under stage ``i - 1``'s command; the held command is ``sum_i b_i u_i``."""

HOLD_PARAMETER = LawParameter(
    "hold", "String", "zoh",
    "Command held over each communication step: zoh (the law at the sample), midpoint or "
    "average (the mean of the law along its own prediction of the step, second order in "
    "the step; assumes fixed steps); zoh-delayed, midpoint-delayed, average-delayed first "
    "predict over one step of delay (Jacobi masters)")
"""How the command held over a step is chosen (:data:`HOLDS`)."""

POLICY_PARAMETERS = (
    LawParameter("omega_max", "Real", 10.0, "Rate limit: |omega| <= omega_max [rad/s]",
                 bounds=POSITIVE),
    LawParameter("margin_warn", "Real", 0.05,
                 "Singularity margin below which the law is guarded and a warning logged, "
                 "in (0, 1) (the margin lies in [0, 1]) [-]", bounds=Interval(0.0, 1.0)),
    LawParameter("tube_min", "Real", 0.05,
                 "Tube margin 1 - kappa d below which the closest point is not trusted and "
                 "the robot drives straight on [-]", bounds=Interval(0.0, 1.0)),
    HOLD_PARAMETER,
)
"""The policy parameters every path-following law takes: singularity, limits, the hold."""

STEERING_PARAMETERS = (
    LawParameter("phi_max", "Real", 1.2, "Steering limit: the law keeps |phi| below "
                 "phi_max < pi/2, where the car model is singular [rad]",
                 bounds=Interval(0.0, math.pi / 2, "(0, pi/2)")),
)
"""The parameters of laws for a plant with a steering angle (car, trailer)."""


def model_parameters(plant: PlantModel) -> tuple[LawParameter, ...]:
    """The controller's model of ``plant``: one parameter per plant length.

    They may differ from the plant's own values (robustness studies, thesis 3.6).
    """
    return tuple(LawParameter(q.name, "Real", q.default,
                              f"Controller's model of the robot: {q.description}",
                              bounds=POSITIVE) for q in plant.parameters)


@dataclass(frozen=True)
class SymbolicModel:
    """The plant as a law derives it: states, vector fields, opaque output.

    Attributes
    ----------
    args : tuple of sympy.Symbol
        The compiled law's leading numeric arguments: the plant state, the
        extension states, then ``lambda`` if it is a state.
    states : tuple of sympy.Symbol
        ``args`` and the output point ``(X, Y)`` (Lie derivatives are taken
        over these; see :func:`controllers.lie.opaque_output`).
    drift : tuple of sympy.Expr
        ``f`` on ``states``.
    inputs : tuple of tuple of sympy.Expr
        ``g_1, ...`` on ``states``: the extension's input first (dynamic
        laws), then the plant's ``omega``.
    alpha : sympy.Expr
        The transversal output ``s(X, Y[, lambda])``, ``s`` opaque.
    lam : sympy.Symbol or None
        The closest-point parameter, if it is a state.
    lam_rate : sympy.Expr or None
        Its exact rate along the drift.
    sigma : tuple of sympy.Expr
        The opaque path ``sigma1(lambda), sigma2(lambda)`` (empty without
        ``lambda``).
    """

    args: tuple[sympy.Symbol, ...]
    states: tuple[sympy.Symbol, ...]
    drift: tuple[sympy.Expr, ...]
    inputs: tuple[tuple[sympy.Expr, ...], ...]
    alpha: sympy.Expr
    lam: sympy.Symbol | None = None
    lam_rate: sympy.Expr | None = None
    sigma: tuple[sympy.Expr, ...] = field(default=())


def symbolic_model(plant: PlantModel, model_params: Mapping[str, Any], speed: Any,
                   extension: Sequence[sympy.Symbol] = (),
                   lam: sympy.Symbol | None = None, lam_in_s: bool = False) -> SymbolicModel:
    """Build the plant model a law differentiates.

    Parameters
    ----------
    plant : PlantModel
        The plant (its columns and output map, written once for numbers and
        symbols).
    model_params : mapping
        The controller's model of the plant (``wheelbase``, ...): numbers or symbols.
    speed : number or sympy.Expr
        The translational speed ``v``: ``v_nominal`` for the fixed-speed
        laws, ``v_nominal + zeta1`` for the dynamic extension.
    extension : sequence of sympy.Symbol
        Extension states ``zeta1, ..., zeta_k`` (2.13, 3.5): a chain of
        integrators ``zeta_i' = zeta_{i+1}``, ``zeta_k' = u1``, whose input
        becomes the first input field.
    lam : sympy.Symbol, optional
        If given, the closest-point parameter joins the state with its
        exact rate (:func:`controllers.lie.closest_point_rate`).
    lam_in_s : bool
        Whether ``s`` depends on ``lambda`` (forms built on the closest point).

    Returns
    -------
    SymbolicModel
    """
    x = sympy.symbols(plant.states, real=True)
    g_v, g_omega = plant.columns(x, model_params, sympy)
    output = plant.output(x, model_params, sympy)
    drift_x = [speed * c for c in g_v]
    zero, one = sympy.S.Zero, sympy.S.One
    drift = [*drift_x, *extension[1:], *([zero] if extension else [])]
    states = [*x, *extension]
    inputs = [[zero] * len(x) + [zero] * (len(extension) - 1) + [one]] if extension else []
    inputs.append([*g_omega, *([zero] * len(extension))])
    lam_rate, sigma = None, ()
    if lam is not None:
        sigma = opaque_curve(lam)
        point_rate = [lie_derivative(h, drift_x, x) for h in output]
        lam_rate = closest_point_rate(sigma, lam, output, point_rate)[0]
        drift.append(lam_rate)
        # No input moves the output point directly: lambda's rate is drift only.
        inputs = [[*g, zero] for g in inputs]
        states.append(lam)
    opaque = opaque_output(output, states, (drift, *inputs), lam if lam_in_s else None)
    return SymbolicModel(tuple(states), opaque.states, opaque.fields[0], opaque.fields[1:],
                         opaque.alpha, lam, lam_rate, tuple(sigma))


class Command(NamedTuple):
    """What a law's control asks for, before the shared limits.

    Attributes
    ----------
    omega : float
        The plant's turn or steering rate.
    margin : float
        The law's singularity margin (1 fine, 0 singular).
    margin_note : callable
        Returns what to log when the margin falls below ``margin_warn``
        (called only then: formatting it at every step would cost more
        than the law's arithmetic).
    rates : tuple of float
        Rates of the law's internal states held over the next step
        (the dynamic extension's ``u1``); limited by ``rate_limits``.
    speed : float or None
        The translational speed to hold, where the hold averaged it (the
        dynamic laws); None: the law's own (:meth:`PathFollowingLaw._plant_speed`).
    memory : object
        The law's discrete state after this evaluation (TrailerATFL's
        switching), committed by the base for the evaluation at the sample
        only (:meth:`PathFollowingLaw._remember`); ``_control`` itself
        changes nothing.
    """

    omega: float
    margin: float
    margin_note: Callable[[], str] = str
    rates: tuple[float, ...] = ()
    speed: float | None = None
    memory: Any = None


@dataclass(frozen=True)
class SymbolicChain:
    """A law's chain derived with some of its numbers as symbols, not compiled.

    What :meth:`PathFollowingLaw.symbolic_chain` returns: the native export
    prints it as C, with the numbers that stay tunable as arguments.

    Attributes
    ----------
    args : tuple of sympy.Symbol
        The compiled chain's arguments ``(*y, *z, [lambda], *jet, [*curve_jet])``.
    exprs : tuple of sympy.Expr
        Its values, in the order the law reads them.
    parameters : dict
        The symbols that stand for numbers (name -> symbol):
        :attr:`PathFollowingLaw.chain_parameters`, then the model's lengths.
    jet : tuple of (i, j, k)
        The partials of the implicit form ``s`` among ``args``
        (:meth:`~controllers.implicit_forms.ImplicitForm.jet_function`).
    curve_order : int
        The derivatives of sigma among ``args`` (-1: none).
    """

    args: tuple[sympy.Symbol, ...]
    exprs: tuple[sympy.Expr, ...]
    parameters: dict[str, sympy.Symbol]
    jet: tuple[Index, ...]
    curve_order: int


class _Point(NamedTuple):
    """What :meth:`PathFollowingLaw._measure_at` found at one state (no side effects)."""

    values: Sequence[float] | None
    """The chain's values where the law is to be trusted, else None."""
    lam: float | None
    tube: float
    trouble: str | None
    """None, ``"state"`` (non-finite state), ``"tube"`` or ``"chain"`` (non-finite values)."""


class PathFollowingLaw(ControlLaw):
    """A law that steers a plant's output point onto a path (the shared part).

    Subclasses set :attr:`plant` and :attr:`relative_degree`, declare their
    outputs and parameters (with :data:`~controllers.path_setup.PATH_PARAMETERS`,
    :data:`POLICY_PARAMETERS`, :func:`model_parameters` of the plant and, for
    a plant with steering, :data:`STEERING_PARAMETERS`), and implement :meth:`_derive`,
    :meth:`_control` and :meth:`_outputs`. The inputs default to the
    plant's states.
    """

    plant: ClassVar[PlantModel]
    relative_degree: ClassVar[int]
    tracks_arc_length: ClassVar[bool] = False
    """Whether the law needs the closest point whatever the form (``eta1``)."""
    diagnostic_outputs: ClassVar[tuple[LawOutput, ...]] = ()
    """Outputs after the law's standard ones, computed by :meth:`_diagnostic_terms`."""
    chain_parameters: ClassVar[tuple[str, ...]] = ("v_nominal",)
    """Attributes the derivation reads that the chain takes as arguments, with the model's
    lengths: not folded into its coefficients, so that the native law, which prints the
    same chain as C, keeps them tunable and computes what this law computes."""

    @property
    def diagnostic_count(self) -> int:
        """How many leading compiled values are diagnostics to repeat while escaping."""
        raise NotImplementedError

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        p = self.params
        self.path, self.form = path_from_params(p, self.model_name)
        self.setup_messages += form_messages(self.form)
        self.model_params = {q.name: float(p[q.name]) for q in self.plant.parameters}
        self.omega_max = float(p["omega_max"])
        self.margin_warn = float(p["margin_warn"])
        self.tube_min = float(p["tube_min"])
        self.phi_max = float(p["phi_max"]) if self.plant.steering is not None else None
        check_turning(self.path, turning_radius(self.model_params, self.phi_max),
                      self.model_name)
        self.setup_messages += path_messages(self.path)
        self.rate_limits: tuple[float, ...] = ()
        """Limits of :attr:`Command.rates`, set by laws that hold rates."""
        hold = str(p.get("hold", "zoh")).strip()
        if hold not in HOLDS:
            raise ParameterError(f"{self.model_name}: hold must be one of {', '.join(HOLDS)}, "
                                 f"got {p.get('hold')!r}")
        self.hold = hold
        self.hold_delayed = hold.endswith("-delayed")
        self.hold_scheme = hold.removesuffix("-delayed")
        self.hold_counts = {"held": 0, "fallback": 0}
        """Evaluations with a step where the scheme held its mean, or fell back to the law
        (at the sample, or at the predicted state for a delayed hold)."""
        self._command_indices = tuple(o.name for o in self.outputs).index("v"), \
            tuple(o.name for o in self.outputs).index("omega")
        self._configure()
        self.projects = self.tracks_arc_length or self.form.uses_projection
        with symbolic_work(self.model_name):
            self._compiled = self._derive_with_parameters()
        self._guess: float | None = None  # warm start of the projection
        # Last finite diagnostics, reported while the law escapes: NaN never leaves it.
        self._diagnostics: tuple[float, ...] = (0.0,) * self.diagnostic_count
        self._eta1 = 0.0
        self._alarms = {k: Alarm() for k in ("margin", "tube", "state")}
        self._limits = CommandLimits(self.omega_max, self.rate_limits, self.phi_max,
                                     self.plant.steering)

    # -- what a law module provides -------------------------------------------
    def _configure(self) -> None:
        """Read the law's own parameters (gains, references); before derivation."""

    def _derive(self) -> Callable[..., Sequence[float]]:
        """Derive the law symbolically; return :meth:`_compile` of its expressions."""
        raise NotImplementedError

    def _control(self, t: float, y: Sequence[float], z: Sequence[float],
                 values: Sequence[float], eta1: float) -> Command:
        """The law's command from the compiled ``values`` at a trusted point."""
        raise NotImplementedError

    def _diagnostic_terms(self, model: SymbolicModel, terms: Linearization) -> list[sympy.Expr]:
        """Expressions for :attr:`diagnostic_outputs` (none by default)."""
        return []

    def _escape_rates(self, z: Sequence[float]) -> tuple[float, ...]:
        """Rates of the internal states while the law escapes (none by default)."""
        return ()

    def _plant_speed(self, z: Sequence[float]) -> float:
        """The speed ``v`` the law commands with internal states ``z`` (the hold's prediction)."""
        raise NotImplementedError

    def _remember(self, memory: Any) -> None:
        """Commit :attr:`Command.memory` of the evaluation at the sample (none by default)."""

    def _outputs(self, y: Sequence[float], z: Sequence[float], diagnostics: Sequence[float],
                 eta1: float, command: Command, tube: float) -> tuple[float, ...]:
        """All outputs in the order of :attr:`outputs`, from the limited command."""
        raise NotImplementedError

    def symbolic_chain(self) -> SymbolicChain:
        """The chain this law evaluates, as SymPy: what the native export prints as C."""
        args, exprs = symbolic_source(self._compiled)
        return SymbolicChain(tuple(args), tuple(exprs), dict(self._chain_symbols),
                             tuple(self._jet_indices), self._curve_order)

    def _derive_with_parameters(self) -> Callable[..., Sequence[float]]:
        """:meth:`_derive` with :attr:`chain_parameters` and the model's lengths as symbols.

        The chain takes their values last (:attr:`_chain_values`); the
        attributes keep their numbers.
        """
        numbers = {name: getattr(self, name) for name in self.chain_parameters}
        self._chain_symbols = {name: sympy.Symbol(name, real=True)
                               for name in (*numbers, *self.model_params)}
        self._chain_values = (*numbers.values(), *self.model_params.values())
        try:
            for name in numbers:
                setattr(self, name, self._chain_symbols[name])
            return self._derive()  # its model's lengths: _symbolic_model
        finally:
            for name, value in numbers.items():
                setattr(self, name, value)

    # -- set-up helpers ---------------------------------------------------------
    def _symbolic_model(self, speed: Any,
                        extension: Sequence[sympy.Symbol] = ()) -> SymbolicModel:
        """This law's :func:`symbolic_model`, with ``lambda`` where needed."""
        lam = self.path.l_symbol if self.projects else None
        lengths = {name: self._chain_symbols[name] for name in self.model_params}
        return symbolic_model(self.plant, lengths, speed, extension, lam,
                              self.form.uses_projection)

    def _compile(self, exprs: Sequence[sympy.Expr],
                 model: SymbolicModel) -> Callable[..., Sequence[float]]:
        """Compile ``exprs`` of ``model`` with the form's jet; set :attr:`_jet`.

        The compiled function takes ``(*y, *z, [lambda], *jet, [*curve_jet])``.
        """
        function, jet, self._curve_order = compile_with_jet(
            exprs, model.args, model.alpha, model.sigma,
            parameters=tuple(self._chain_symbols.values()))
        self._jet_indices = jet  # the partials of s the chain takes (the native export's too)
        self._jet = law_jet(self.form, jet, self.path)
        if self._curve_order >= 0:  # the curve's derivatives now, not at the first step
            self.path.jet_function(self._curve_order)
        return function

    # -- evaluation: project -> chain -> hold -> policy --------------------------
    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = (), *,
                 step: float | None = None, previous: Sequence[float] = ()) -> Evaluation:
        """Return the outputs for time ``t``, plant state ``y``, law states ``z``.

        Parameters
        ----------
        t : float
            Time.
        y : sequence of float
            Plant state in the order of :attr:`inputs`.
        z : sequence of float
            The law's internal states (empty: :meth:`initial_state`).
        step : float, optional
            The communication step the command will be held over (the
            hold's prediction, the steering limit's time constant); None at
            initialization.
        previous : sequence of float, optional
            The outputs of the last communication point, the command the
            plant holds until ``t`` (the ``*-delayed`` holds).

        Returns
        -------
        Evaluation
            Finite outputs always; a warning when the policy acted.
        """
        z = list(z) if len(z) else self.initial_state()
        notes: list[str] = []
        point = self._measure_at(y, z, self._guess)
        self._report(point, notes)
        if point.lam is not None:
            self._guess = point.lam
            self._eta1 = self.path.arc_length(point.lam)
        at = y  # the state the policy limits the command at
        if point.values is None:
            command = Command(self._straighten(y), 0.0, rates=self._escape_rates(z))
        else:
            self._diagnostics = tuple(point.values[:self.diagnostic_count])
            command = self._control(t, y, z, point.values, self._eta1)
            self._remember(command.memory)
            if self._alarms["margin"].update(command.margin < self.margin_warn,
                                             command.margin > 2.0 * self.margin_warn):
                notes.append(command.margin_note())
            if step is not None and self.hold != "zoh":
                held = self._look_ahead(t, y, z, command, point.lam, step, previous)
                if held is not None:
                    command, at = held
        command = self._limit(at, command, notes, step)
        outputs = self._outputs(y, z, self._diagnostics, self._eta1, command, point.tube)
        return Evaluation(tuple(map(float, outputs)), "; ".join(notes) or None,
                          hold=command.rates)

    def _measure_at(self, y: Sequence[float], z: Sequence[float],
                    guess: float | None) -> _Point:
        """Project (from ``guess``) and evaluate the chain at ``(y, z)``; no side effects.

        ``values`` is None where the law is not to be trusted: a non-finite
        state, the closest point outside the tube (near a centre of
        curvature), or non-finite chain values. Where ``s`` itself cannot be
        evaluated (the robot left its domain) a PathError is raised.
        """
        if not (all(map(math.isfinite, y)) and all(map(math.isfinite, z))):
            return _Point(None, None, 0.0, "state")
        point = self.plant.output(y, self.model_params)
        lam: float | None = None
        tube = 1.0
        if self.projects:
            lam = self.path.project(point, guess).l
            tube = self.path.tube_margin(lam, point)
            if tube < self.tube_min:
                return _Point(None, lam, tube, "tube")
        try:
            jet = self._jet(point[0], point[1], lam if lam is not None else 0.0)
            curve = self.path.curve_jet(lam, self._curve_order) if lam is not None else ()
            values = self._compiled(*y, *z, *(() if lam is None else (lam,)), *jet, *curve,
                                    *self._chain_values)
        except (ArithmeticError, ValueError) as error:
            raise PathError(f"{self.form.name}: cannot evaluate s and its derivatives at the "
                            f"output of state {tuple(round(v, 6) for v in y)}: "
                            f"{error_text(error)}") from None
        if not all(map(math.isfinite, values)):
            return _Point(None, lam, tube, "chain")
        return _Point(values, lam, tube, None)

    def _report(self, point: _Point, notes: list[str]) -> None:
        """The alarms of :meth:`_measure_at`'s findings at the sample, logged once each."""
        state = self._alarms["state"]
        if point.trouble == "state":
            if state.update(True, False):
                notes.append("non-finite plant or law state; driving straight on")
            return
        if self.projects and self._alarms["tube"].update(point.tube < self.tube_min,
                                                         point.tube > 2.0 * self.tube_min):
            notes.append(f"closest point leaves the tubular neighbourhood (tube margin "
                         f"{point.tube:.3g} < tube_min {self.tube_min:g}: the robot is near a "
                         "centre of curvature of the path); driving straight on until it "
                         "recovers")
        if point.trouble == "tube":
            return
        finite = point.trouble is None
        if state.update(not finite, finite):
            notes.append("the law's chain is not finite here; driving straight on")

    def _trusted_command(self, t: float, y: Sequence[float], z: Sequence[float],
                         guess: float | None, step: float) -> tuple[Command, float | None] | None:
        """The law's command at a predicted state, or None where the hold must not use it.

        Pure: the projection starts from ``guess``, nothing is logged or
        remembered. None for an untrusted point (:meth:`_measure_at`), a
        margin below ``margin_warn``, or a command a limit would change.
        """
        point = self._measure_at(y, z, guess)
        if point.values is None:
            return None
        eta1 = self.path.arc_length(point.lam) if point.lam is not None else self._eta1
        command = self._control(t, y, z, point.values, eta1)
        if command.margin < self.margin_warn or self._limits.acts(y, command.omega,
                                                                   command.rates, step):
            return None
        return command, point.lam

    def _look_ahead(self, t: float, y: Sequence[float], z: Sequence[float], command: Command,
                    lam: float | None, step: float, previous: Sequence[float]
                    ) -> tuple[Command, Sequence[float]] | None:
        """The command to hold over ``[t, t + step]`` by :attr:`hold`, and the state it is for.

        ``command`` is the law at the sample ``(y, z)``, ``lam`` its closest
        point; the held command keeps its margin (an output, as the chain's
        states are: of the sample). None: fall back to ``zoh`` at the sample
        (module docstring, *The hold*). A delayed hold falls back to the law
        at the predicted ``x(t)`` where only its stages fail (so that under
        Jacobi it does what the undelayed hold does under Gauss-Seidel), to
        the sample where the prediction itself fails.
        """
        actual, fallback = command, None
        self.hold_counts["fallback"] += 1  # until the mean is formed
        try:
            if self.hold_delayed and len(previous):
                # The plant moves under the command it holds until t: predict x(t).
                iv, iw = self._command_indices
                y = step_held(self.plant, t - step, y, (previous[iv], previous[iw]),
                              self.model_params, step)
                point = self._measure_at(y, z, lam)
                if point.values is None:
                    return None
                lam = point.lam
                eta1 = self.path.arc_length(lam) if lam is not None else self._eta1
                command = self._control(t, y, z, point.values, eta1)
                fallback = actual._replace(omega=command.omega, rates=command.rates), y
            if command.margin < self.margin_warn or self._limits.acts(y, command.omega,
                                                                      command.rates, step):
                return fallback
            nodes, weights = HOLD_TABLEAUS[self.hold_scheme]
            stages = [(self._plant_speed(z), command.omega, *command.rates)]
            for c in nodes[1:]:
                last = stages[-1]
                x_c = step_held(self.plant, t, y, last[:2], self.model_params, c * step)
                z_c = self.advance(z, last[2:], c * step)
                found = self._trusted_command(t + c * step, x_c, z_c, lam, step)
                if found is None:
                    return fallback
                stage = found[0]
                stages.append((self._plant_speed(z_c), stage.omega, *stage.rates))
        except (ArithmeticError, ValueError):  # PathError, ParameterError: not over this step
            return fallback
        first = stages[0]
        held = []
        for k in range(len(first)):  # first + sum b_i (u_i - first): exact where all agree
            total = 0.0
            for b, stage in zip(weights[1:], stages[1:]):
                total += b * (stage[k] - first[k])
            held.append(first[k] + total)
        self.hold_counts["fallback"] -= 1
        self.hold_counts["held"] += 1
        return actual._replace(omega=held[1], rates=tuple(held[2:]), speed=held[0]), y

    def _straighten(self, y: Sequence[float]) -> float:
        """The escape's steering: wheels straight (car), no turn (unicycle)."""
        if self.plant.steering is None or not math.isfinite(y[self.plant.steering]):
            return 0.0
        return -y[self.plant.steering]

    def _limit(self, y: Sequence[float], command: Command, notes: list[str],
               step: float | None = None) -> Command:
        """The shared limits (:class:`~controllers.policy.CommandLimits`), held over ``step``."""
        omega, rates = self._limits.apply(y, command.omega, command.rates, notes, step)
        return command._replace(omega=omega, rates=rates)
