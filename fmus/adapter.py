"""Thin pythonfmu adapters: plant models and control laws as FMI 2.0 slaves.

The adapters hold no mathematics. They register variables, call
:mod:`plants` or :mod:`controllers`, translate failures into FMI status and
log lines, and write a model description that tells the truth:

* every output is ``initial="calculated"`` and listed in
  ``InitialUnknowns`` (pythonfmu omits both, which validators flag);
* ``ModelStructure/Outputs`` declares the real ``dependencies`` on inputs
  (plants: none; the static laws: their inputs), so masters see no false
  algebraic loop (pythonfmu issue 258).
"""
from __future__ import annotations

import math
from typing import Any, Callable, ClassVar, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu import Integer, Real, String
from pythonfmu.enums import Fmi2Status

from ..controllers.errors import one_line
from ..controllers.law import ControlLaw
from ..plants.integrate import step_held
from ..plants.model import PlantModel, PlantParameterError

__all__ = ["FmuAdapter", "PlantSlave", "ControllerSlave", "escape_log"]

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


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
    def _log(self, message: str, status: Fmi2Status = Fmi2Status.ok) -> None:
        self.log(escape_log(f"{self.instance_name}: {message}"), status)

    def _fail(self, where: str, error: BaseException) -> None:
        self._log(f"{where}: {error}", Fmi2Status.error)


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
                             "follows the path [m]",
                             getter=lambda i=i: model.output(self._state(), self._params)[i],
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

    def exit_initialization_mode(self) -> None:
        # A Python exception here would become fmi2Fatal, after which a
        # master may call nothing; a bad parameter fails the first step
        # (fmi2Discard) instead, with the reason in the log.
        try:
            self.model.check_params({**self._initial, **self._params})
            self._invalid = None
        except PlantParameterError as error:
            self._invalid = str(error)
            self._log(self._invalid, Fmi2Status.error)
        self._x = list(self._state())

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._invalid:
            self._log(self._invalid, Fmi2Status.error)
            return False
        if not all(math.isfinite(u) for u in self._u):
            self._log(f"non-finite input {dict(zip(self.model.inputs, self._u))} "
                      f"at t = {current_time:.6g}", Fmi2Status.error)
            return False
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
        self._time = start_time

    def _output(self, i: int) -> float:
        if self._stale:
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
        """
        self._stale = False  # also on failure: one attempt per new input
        if self._build_error is not None:
            return False
        try:
            if self._instance is None:
                self._instance = self.law(self._params)
                self._z = self._instance.initial_state()
                for is_warning, text in self._instance.setup_messages:
                    self._log(text, Fmi2Status.warning if is_warning else Fmi2Status.ok)
        except (ArithmeticError, ValueError, RecursionError) as error:
            self._build_error = self._failure = f"invalid parameters: {error}"
            self._log(self._failure, Fmi2Status.error)
            return False
        try:
            result = self._instance.evaluate(self._time, self._y, self._z)
        except (ArithmeticError, ValueError) as error:
            self._failure = f"control law failed at t = {self._time:.6g}: {error}"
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
            self._hold = result.hold
        return True

    def exit_initialization_mode(self) -> None:
        # Never raise here: a Python exception becomes fmi2Fatal, after
        # which a master may call nothing. A failure is reported by the
        # first do_step (fmi2Discard), its reason already in the log.
        self._stale = True
        self._evaluate(at_step=True)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._instance is None or self._failure is not None:
            # Not built yet, or failed before: try again with the current
            # parameters and inputs (a corrected parameter clears it).
            self._stale = True
            if not self._evaluate(at_step=True):
                if self._build_error is not None:  # logged once already: repeat it
                    self._log(self._build_error, Fmi2Status.error)
                return False
        # Internal states advance with the rates held since the last
        # communication point; the plant meanwhile held our outputs.
        self._z = self._instance.advance(self._z, self._hold, step_size)
        self._time = current_time + step_size
        self._stale = True
        return self._evaluate(at_step=True)
