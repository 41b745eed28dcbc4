"""Thin pythonfmu adapters: plant models and control laws as FMI 2.0 slaves.

The adapters hold no mathematics. They register variables, call
:mod:`plants` or :mod:`controllers`, translate failures into FMI status and
log lines, and write a model description that tells the truth:

* every output is ``initial="calculated"`` and listed in
  ``InitialUnknowns`` (pythonfmu omits both, which validators flag);
* ``ModelStructure/Outputs`` declares the real ``dependencies`` on inputs
  (plants: none; the static laws: their inputs), so masters see no false
  algebraic loop (https://github.com/NTNU-IHB/PythonFMU/issues/258).

How pythonfmu 0.7 turns Python into FMI status, and what follows for us:

* ``do_step`` returning True is fmi2OK; False is fmi2Discard (and the wrapper
  then answers ``fmi2GetRealStatus(fmi2LastSuccessfulTime)`` with the
  step's start and ``fmi2GetBooleanStatus(fmi2Terminated)`` with true, for
  the rest of the instance's life). A Python status of fmi2Error is not
  reachable: the wrapper has no path for it.
* Any exception out of a Python method is fmi2Fatal, and the wrapper then
  releases the Python instance (later calls on it are undefined). So no
  exception leaves these adapters: every refused call is a False from
  ``do_step`` with an fmi2Error log line saying why.
* ``fmi2Reset`` constructs a new Python instance of the slave class (every
  variable back to its start value, the lifecycle back to instantiated).

The lifecycle is checked here (:class:`FmuAdapter`): a ``do_step`` before
``exitInitializationMode`` or after ``terminate``, with a step size that
is not positive and finite, or at a communication point that is not the
end of the last successful step (within :data:`TIME_TOLERANCE` relative to
the time scale) is refused, as is a step with a non-finite input (the log
names it). A refused step changes nothing: the instance stays at the
communication point it had, and a master that retries that point (finite
inputs set) goes on from there.
"""
from __future__ import annotations

import contextlib
import math
import warnings
from typing import Any, Callable, ClassVar, Iterator, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu import Integer, Real, String
from pythonfmu.enums import Fmi2Status

from ..controllers.errors import error_text, one_line
from ..controllers.law import ControlLaw
from ..plants.integrate import step_held
from ..plants.model import PlantModel, PlantParameterError

__all__ = ["FmuAdapter", "PlantSlave", "ControllerSlave", "escape_log", "TIME_TOLERANCE"]

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}

TIME_TOLERANCE = 1e-9
"""How far ``currentCommunicationPoint`` may lie from the end of the last
step, relative to ``max(1, |t|)``: masters that accumulate ``t += h`` (ecos)
or compute ``t0 + k h`` (ours, libcosim) differ from our ``t + h`` by a few
rounding errors of ``t``, far below this; a skipped or repeated step is far
above it."""


def non_finite(names: Sequence[str], values: Sequence[float]) -> str | None:
    """Return ``"omega = nan"`` for the first value that is not finite, or None."""
    for name, value in zip(names, values):
        if not math.isfinite(value):
            return f"{name} = {value}"
    return None


def _describe(error: BaseException) -> str:
    """``str(error)``, prefixed with its type where that is not a plain value error."""
    if isinstance(error, (ValueError, ArithmeticError)):
        return error_text(error)
    return f"{type(error).__name__}: {error}"


def escape_log(message: str) -> str:
    """Return ``message`` safe for pythonfmu's C-format logger.

    pythonfmu hands log text to the host as a printf format string: a
    ``%`` would be read as a conversion and can crash the host. The text is
    also kept to one line.
    """
    return one_line(str(message)).replace("%", "%%")


class FmuAdapter(Fmi2Slave):
    """Common base: variable registration, dependencies, logging."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        # output name -> (names it depends on directly, at initialization)
        self._dependencies: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {}
        self._phase = "instantiated"  # -> "initialization" -> "stepping" -> "terminated"
        self._start_time = 0.0
        self._next_time = math.nan  # where the next do_step must start
        self._broken: str | None = None  # an unexpected failure: every step is refused
        self._warned: set[str] = set()  # numerical warnings logged already

    # -- lifecycle -----------------------------------------------------------
    # pythonfmu calls these; none may raise (an exception is fmi2Fatal).
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._start_time = start_time

    def enter_initialization_mode(self) -> None:
        self._phase = "initialization"

    def exit_initialization_mode(self) -> None:
        self._phase = "stepping"
        self._next_time = self._start_time
        try:
            with self._numerics():
                self._initialized()
        except Exception as error:  # noqa: BLE001 - never fmi2Fatal; refused at do_step
            self._broken = f"initialization failed: {_describe(error)}"
            self._log(self._broken, Fmi2Status.error)

    def terminate(self) -> None:
        self._phase = "terminated"

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Check the call against the FMI lifecycle, then :meth:`_step`.

        Returns False (fmi2Discard) with an fmi2Error log line for a call
        the FMU refuses; the instance then stays where it was.
        """
        problem = self._step_problem(current_time, step_size)
        if problem is None and self._broken is not None:
            problem = self._broken
        if problem is not None:
            self._log(problem, Fmi2Status.error)
            return False
        try:
            with self._numerics():
                done = self._step(current_time, step_size)
        except Exception as error:  # noqa: BLE001 - never fmi2Fatal
            self._fail(f"step failed at t = {current_time:.6g}", error)
            return False
        if done:
            self._next_time = current_time + step_size
        return done

    def _step_problem(self, t: float, h: float) -> str | None:
        """Why ``do_step(t, h)`` is not a legal call now, or None."""
        if self._phase != "stepping":
            when = "after terminate" if self._phase == "terminated" \
                else "before exitInitializationMode"
            return f"doStep called {when}; the step is refused"
        if not (math.isfinite(h) and h > 0.0):
            return f"communication step size must be positive and finite, got h = {h!r}"
        expected = self._next_time
        if not (math.isfinite(t)
                and abs(t - expected) <= TIME_TOLERANCE * max(1.0, abs(expected))):
            return (f"currentCommunicationPoint {t!r} is not the end of the last step "
                    f"({expected!r}); this FMU can neither skip ahead nor go back "
                    "(canGetAndSetFMUstate = false)")
        return None

    def _initialized(self) -> None:
        """What the adapter does when initialization ends (may raise)."""

    def _step(self, current_time: float, step_size: float) -> bool:
        """One legal communication step; False refuses it, leaving the state as it was."""
        raise NotImplementedError

    # -- registration -------------------------------------------------------
    def _add_input(self, name: str, description: str, setter: Callable[[float], None],
                   getter: Callable[[], float]) -> None:
        self.register_variable(Real(name, causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous,
                                    description=description, getter=getter, setter=setter))

    def _add_output(self, name: str, description: str, getter: Callable[[], float],
                    depends_on: Sequence[str], initial_depends_on: Sequence[str]) -> None:
        self.register_variable(Real(name, causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.calculated,
                                    description=description, getter=getter))
        self._dependencies[name] = (tuple(depends_on), tuple(initial_depends_on))

    def _add_parameter(self, name: str, type_name: str, description: str,
                       getter: Callable[[], Any], setter: Callable[[Any], None]) -> None:
        self.register_variable(_TYPES[type_name](name, causality=Fmi2Causality.parameter,
                                                 variability=Fmi2Variability.fixed,
                                                 description=description,
                                                 getter=getter, setter=setter))

    # -- model description ---------------------------------------------------
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """Return the model description with a truthful ModelStructure."""
        root = super().to_xml(model_options or {})
        structure = root.find("ModelStructure")
        if structure is None:  # pythonfmu 0.7's to_xml always writes one
            raise RuntimeError(f"{type(self).__name__}: pythonfmu wrote a model description "
                               "without ModelStructure")
        for child in list(structure):
            structure.remove(child)
        index = {v.name: str(vr + 1) for vr, v in self.vars.items()}
        outputs = [v.name for v in self.vars.values() if v.causality == Fmi2Causality.output]
        if outputs:
            node = SubElement(structure, "Outputs")
            for name in outputs:
                deps = " ".join(index[d] for d in self._dependencies[name][0])
                SubElement(node, "Unknown", index=index[name], dependencies=deps)
            node = SubElement(structure, "InitialUnknowns")
            for name in outputs:
                deps = " ".join(sorted({index[d] for d in self._dependencies[name][1]}, key=int))
                SubElement(node, "Unknown", index=index[name], dependencies=deps)
        return root

    # -- logging and status --------------------------------------------------
    @contextlib.contextmanager
    def _numerics(self) -> Iterator[None]:
        """Route numpy's and Python's warnings to the FMU log, once per message.

        Printed by Python they would carry the path of this FMU's unpacked
        copy of our sources, a temporary folder, and bypass the master.
        """
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield
        for warning in caught:
            text = f"{warning.category.__name__}: {one_line(str(warning.message))}"
            if text not in self._warned:
                self._warned.add(text)
                self._log(f"numerical warning at t = {self._next_time:.6g}: {text}",
                          Fmi2Status.warning)

    def _log(self, message: str, status: Fmi2Status = Fmi2Status.ok) -> None:
        self.log(escape_log(f"{self.instance_name}: {message}"), status)

    def _fail(self, where: str, error: BaseException) -> None:
        self._log(f"{where}: {_describe(error)}", Fmi2Status.error)


class PlantSlave(FmuAdapter):
    """FMU adapter of a :class:`plants.model.PlantModel`.

    Inputs are held over each ``do_step`` and the state is integrated with
    :func:`plants.integrate.step_held`. Outputs are the states and the
    output point ``(px, py)``; they depend on no input.
    """

    model: ClassVar[PlantModel]

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        model = self.model
        self.description = f"Kinematic {model.name} plant (pathfollow-fmu)"
        self._params = model.default_params()
        self._initial = {f"{s}0": 0.0 for s in model.states}
        self._u = [0.0] * len(model.inputs)
        self._x: list[float] | None = None  # None until initialization ends
        self._invalid: str | None = None     # why the parameters cannot be used
        for i, (name, text) in enumerate(zip(model.inputs, model.input_descriptions)):
            self._add_input(name, text, setter=self._input_setter(i),
                            getter=lambda i=i: self._u[i])
        for i, (name, text) in enumerate(zip(model.states, model.state_descriptions)):
            self._add_output(name, text, getter=lambda i=i: self._state()[i], depends_on=(),
                             initial_depends_on=(f"{name}0",))
        for i, name in enumerate(("px", "py")):
            self._add_output(name, f"Output point {'xy'[i]} coordinate, the point that "
                             "follows the path [m]", getter=lambda i=i: self._point(i),
                             depends_on=(), initial_depends_on=self._output_dependencies(i))
        for state, text in zip(model.states, model.state_descriptions):
            name = f"{state}0"
            self._add_parameter(name, "Real", f"Initial value of {state}: {text}",
                                getter=lambda n=name: self._initial[n],
                                setter=lambda v, n=name: self._initial.__setitem__(n, float(v)))
        for p in model.parameters:
            self._add_parameter(p.name, "Real", p.description,
                                getter=lambda n=p.name: self._params[n],
                                setter=lambda v, n=p.name: self._params.__setitem__(n, float(v)))

    def _input_setter(self, i: int) -> Callable[[float], None]:
        def setter(value: float) -> None:
            self._u[i] = value
        return setter

    def _state(self) -> list[float]:
        if self._x is None:  # in initialization mode the state is the start state
            return [self._initial[f"{s}0"] for s in self.model.states]
        return self._x

    def _point(self, i: int) -> float:
        # A getter must not raise (fmi2Fatal): start values the first step
        # will refuse (an infinite angle, say) read as NaN until then.
        try:
            return self.model.output(self._state(), self._params)[i]
        except (ArithmeticError, ValueError):
            return math.nan

    def _output_dependencies(self, i: int) -> tuple[str, ...]:
        # Which parameters the output point depends on, found by perturbing
        # each one at a generic state: exact for these smooth output maps.
        model = self.model
        x = [0.3 + 0.1 * k for k in range(len(model.states))]
        params = {p.name: p.default for p in model.parameters}
        base = model.output(x, params)[i]
        names = []
        for k, state in enumerate(model.states):
            moved = list(x)
            moved[k] += 1e-3
            if model.output(moved, params)[i] != base:
                names.append(f"{state}0")
        for p in model.parameters:
            moved = dict(params, **{p.name: p.default + 1e-3})
            if model.output(x, moved)[i] != base:
                names.append(p.name)
        return tuple(names)

    def _initialized(self) -> None:
        # A bad parameter fails every step (fmi2Discard) with the reason in the
        # log; an exception here would be fmi2Fatal.
        try:
            self.model.check_params({**self._initial, **self._params})
            self._invalid = None
        except PlantParameterError as error:
            self._invalid = str(error)
            self._log(self._invalid, Fmi2Status.error)
        self._x = list(self._state())

    def _step(self, current_time: float, step_size: float) -> bool:
        if self._invalid:
            self._log(self._invalid, Fmi2Status.error)
            return False
        problem = non_finite(self.model.inputs, self._u)
        if problem is not None:
            self._log(f"non-finite input {problem} at t = {current_time:.6g}",
                      Fmi2Status.error)
            return False
        if self._x is None:  # _initialized sets it; when it fails, do_step refuses first
            raise RuntimeError("no state: initialization did not complete")
        try:
            x = step_held(self.model, current_time, self._x, self._u, self._params, step_size)
        except (ArithmeticError, ValueError) as error:
            self._fail(f"integration failed at t = {current_time:.6g}", error)
            return False
        if not all(math.isfinite(v) for v in x):
            self._log(f"state became non-finite in [{current_time:.6g}, "
                      f"{current_time + step_size:.6g}]", Fmi2Status.error)
            return False
        self._x = x
        return True


class ControllerSlave(FmuAdapter):
    """FMU adapter of a :class:`controllers.law.ControlLaw`.

    The outputs are a map of the plant outputs sampled at the current
    communication point (and of the law's internal states, for the dynamic
    laws), so they depend directly on the inputs (declared in the model
    description). Outputs are recomputed whenever an input changed, so they
    are right at t = 0 after initialization, and at the end of each
    ``do_step`` for the new time. A dynamic law's extension states are
    integrated in ``do_step`` with their rate held from the previous
    communication point, while the plant holds ``v`` and ``omega``. The law
    is built (symbolic setup) on first use, and again if a parameter
    changes during initialization.

    The evaluation at the end of ``do_step(t, h)`` computes the command held
    over ``[t + h, t + 2 h]``; it is given ``h`` as that step's length (a
    fixed-step master's; the laws' ``hold`` predicts over it) and the
    outputs of the last communication point (what the plant holds meanwhile
    under a master with one step of delay). The evaluation at
    initialization has no step (``step=None``); an output read after new
    inputs reuses the step and outputs the last communication point used.
    """

    law: ClassVar[type[ControlLaw]]

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        law = self.law
        self.description = law.description
        self._params = law.defaults()
        self._y = [0.0] * len(law.inputs)
        self._out = [0.0] * len(law.outputs)
        self._time = 0.0
        self._instance: ControlLaw | None = None
        self._z: list[float] = []      # the law's internal states (dynamic laws)
        self._hold: tuple[float, ...] = ()
        self._held = False  # _hold comes from a successful communication point
        self._step_size: float | None = None  # the step the outputs are held over (None: t0)
        self._previous: tuple[float, ...] = ()  # the outputs of the last communication point
        self._issued: tuple[float, ...] = ()    # the outputs of this communication point
        self._stale = True
        self._failure: str | None = None      # why the last evaluation failed
        self._build_error: str | None = None  # why the law cannot be built
        for i, (name, text) in enumerate(zip(law.inputs, law.input_descriptions)):
            self._add_input(name, text, setter=self._input_setter(i),
                            getter=lambda i=i: self._y[i])
        parameter_names = [p.name for p in law.parameters]
        for i, out in enumerate(law.outputs):
            self._add_output(out.name, out.description, getter=lambda i=i: self._output(i),
                             depends_on=law.inputs,
                             initial_depends_on=(*law.inputs, *parameter_names))
        for p in law.parameters:
            self._add_parameter(p.name, p.type, p.description,
                                getter=lambda n=p.name: self._params[n],
                                setter=self._parameter_setter(p.name))

    def _input_setter(self, i: int) -> Callable[[float], None]:
        def setter(value: float) -> None:
            if value != self._y[i]:
                self._y[i] = value
                self._stale = True
        return setter

    def _parameter_setter(self, name: str) -> Callable[[Any], None]:
        def setter(value: Any) -> None:
            self._params[name] = value
            self._instance = None  # rebuilt with the new value when needed
            self._build_error = None
            self._failure = None
            self._stale = True
        return setter

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        super().setup_experiment(start_time, stop_time, tolerance)
        self._time = start_time

    def _output(self, i: int) -> float:
        if self._stale:
            with self._numerics():
                self._evaluate()
        return self._out[i]

    def _evaluate(self, at_step: bool = False) -> bool:
        """Recompute the outputs; on failure keep the last finite ones.

        ``at_step``: this is the evaluation at a communication point (the
        end of ``do_step`` or of initialization); only it sets the rate held
        over the next step. An output read after the master set new inputs
        updates the outputs (feedthrough) but not that rate, so the result
        of ``do_step`` never depends on whether outputs were read (FMI).

        A law that cannot be built is not rebuilt (nor logged again) until a
        parameter changes; the failure is reported by the next ``do_step``.
        Nothing raises out of here (a getter calls it): a law that cannot be
        built for another reason than its parameters (python-control missing
        for an ``*_lqr`` design, say) is reported the same way.
        """
        self._stale = False  # also on failure: one attempt per new input
        if self._build_error is not None:
            return False
        try:
            if self._instance is None:
                self._instance = self.law(self._params)
                self._z = self._instance.initial_state()
                self._hold, self._held = (), False
                self._step_size, self._previous, self._issued = None, (), ()
                for is_warning, text in self._instance.setup_messages:
                    self._log(text, Fmi2Status.warning if is_warning else Fmi2Status.ok)
        except (ArithmeticError, ValueError, RecursionError) as error:
            self._build_error = self._failure = f"invalid parameters: {error}"
            self._log(self._failure, Fmi2Status.error)
            return False
        except Exception as error:  # noqa: BLE001 - ImportError and the like: never fmi2Fatal
            self._build_error = self._failure = f"cannot build the law: {_describe(error)}"
            self._log(self._failure, Fmi2Status.error)
            return False
        problem = non_finite(self.law.inputs, self._y)
        if problem is not None:
            self._failure = f"non-finite input {problem} at t = {self._time:.6g}"
            self._log(self._failure, Fmi2Status.error)
            return False
        try:
            result = self._instance.evaluate(self._time, self._y, self._z,
                                             step=self._step_size, previous=self._previous)
        except Exception as error:  # noqa: BLE001 - a getter must not raise
            self._failure = f"control law failed at t = {self._time:.6g}: {_describe(error)}"
            self._log(self._failure, Fmi2Status.error)
            return False
        if result.warning:
            self._log(f"t = {self._time:.6g}: {result.warning}", Fmi2Status.warning)
        if not all(math.isfinite(v) for v in result.values):
            self._failure = f"non-finite output at t = {self._time:.6g}"
            self._log(self._failure, Fmi2Status.error)
            return False
        self._failure = None
        self._out = list(result.values)
        if at_step:
            self._hold, self._held = result.hold, True
            self._issued = result.values
        return True

    def _initialized(self) -> None:
        # A failure is reported by the first do_step (fmi2Discard), its
        # reason already in the log.
        self._stale = True
        self._evaluate(at_step=True)

    def _step(self, current_time: float, step_size: float) -> bool:
        problem = non_finite(self.law.inputs, self._y)
        if problem is not None:
            self._log(f"non-finite input {problem} at t = {current_time:.6g}",
                      Fmi2Status.error)
            return False
        if self._instance is None or not self._held:
            # Not built yet, or no communication point evaluated yet: try
            # again with the current parameters and inputs (a corrected
            # parameter clears a failure).
            self._stale = True
            if not self._evaluate(at_step=True):
                if self._build_error is not None:  # logged once already: repeat it
                    self._log(self._build_error, Fmi2Status.error)
                return False
        instance = self._instance
        assert instance is not None  # built by the successful _evaluate above, if not before
        # Internal states advance with the rates held since the last
        # communication point; the plant meanwhile held our outputs.
        saved = self._z, self._time, self._out, self._step_size, self._previous, self._issued
        self._z = instance.advance(self._z, self._hold, step_size)
        self._time = current_time + step_size
        self._step_size, self._previous = step_size, self._issued
        self._stale = True
        if self._evaluate(at_step=True):
            return True
        # refused: still at current_time
        self._z, self._time, self._out, self._step_size, self._previous, self._issued = saved
        return False
