"""The closed loop of a control law and a plant, in-process, without FMUs.

Two loops, the two references the co-simulation is measured against:

:func:`sampled_loop`
    The sampled-data loop the FMUs run under our master: the plant
    integrated with :func:`pathfollow.plants.step_held` while it holds the
    law's commands (held over each step), the law evaluated at the
    communication points (given the step and the last outputs, as the
    adapter gives them: the laws' ``hold``), its internal states advanced
    with the rate of the previous communication point
    (:meth:`ControlLaw.advance` with :attr:`Evaluation.hold`), in the order
    of ``fmus/adapter.py``
    (``PlantSlave``, ``ControllerSlave``) under the master's ``gauss-seidel``
    or ``jacobi`` stepping. Its rows equal the master's to rounding.
:func:`continuous_loop`
    The same law applied continuously, plant and internal states closed in
    one :func:`scipy.integrate.solve_ivp` model: the limit the sampled loop
    approaches as the step shrinks (first order in ``h`` with ``hold =
    zoh``, second with ``average``).

Both use only the public interface of :class:`ControlLaw` (``inputs``,
``outputs``, ``initial_state``, ``evaluate``, ``advance``), so they serve
every law, and the law is passed built: its set-up is not part of a loop.
The law's inputs are read by name from the plant's outputs (its states,
then ``px`` and ``py``), its outputs ``v`` and ``omega`` drive the plant's
inputs of the same names.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Literal, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..controllers.law import ControlLaw, Evaluation
from ..plants.integrate import step_held
from ..plants.model import PlantModel

__all__ = ["LoopResult", "Order", "sampled_loop", "continuous_loop", "integrator_chain_rate",
           "time_grid"]

Order = Literal["gauss-seidel", "jacobi"]
StateRate = Callable[[Sequence[float], Sequence[float]], list]


@dataclass(frozen=True)
class LoopResult:
    """The rows of a sampled closed loop, one per communication point.

    Attributes
    ----------
    time : ndarray, shape (m,)
        Communication points ``t_0 .. t_m-1``.
    states : ndarray, shape (m, n)
        Plant state at each communication point (``state_names``).
    outputs : ndarray, shape (m, p)
        Law outputs at each communication point (``output_names``): what
        the controller FMU shows there, the command held over the next step
        (``gauss-seidel``) or over the step after it (``jacobi``).
    law_states : ndarray, shape (m, q)
        The law's internal states (extension states of the dynamic laws;
        ``q = 0`` for static laws).
    points : ndarray, shape (m, 2)
        The plant's output point ``(px, py)``.
    warnings : tuple of (int, str)
        ``(row, text)`` of every evaluation at a communication point that
        returned a warning.
    state_names, output_names : tuple of str
        Column names of ``states`` and ``outputs``.
    failure : str or None
        Why the loop stopped early (the rows before are kept), else None.
    """

    time: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    law_states: np.ndarray
    points: np.ndarray
    warnings: tuple[tuple[int, str], ...]
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    failure: str | None = None

    def column(self, name: str) -> np.ndarray:
        """Return a column by the master's name (``time``, ``plant.x``, ``controller.v``).

        Parameters
        ----------
        name : str
            ``"time"``, ``"plant.<state>"``, ``"plant.px"``, ``"plant.py"`` or
            ``"controller.<output>"``, as in
            :class:`pathfollow.ssp.master.SimulationResult`.

        Returns
        -------
        ndarray, shape (m,)

        Raises
        ------
        KeyError
            For a name that is not a column.
        """
        component, _, variable = name.partition(".")
        if name == "time":
            return self.time
        if component == "plant" and variable in ("px", "py"):
            return self.points[:, ("px", "py").index(variable)]
        if component == "plant" and variable in self.state_names:
            return self.states[:, self.state_names.index(variable)]
        if component == "controller" and variable in self.output_names:
            return self.outputs[:, self.output_names.index(variable)]
        raise KeyError(f"no column {name!r} (plant states {', '.join(self.state_names)}, px, "
                       f"py; controller outputs {', '.join(self.output_names)})")


def time_grid(start_time: float, stop_time: float, step_size: float) -> np.ndarray:
    """Return the master's communication points ``t_k = t0 + k h``.

    The last step is shortened to end exactly at the stop time, as in
    :mod:`pathfollow.ssp.master` (time on an integer grid, never ``t += h``).

    Parameters
    ----------
    start_time, stop_time : float
        ``stop_time >= start_time``.
    step_size : float
        ``h > 0``.

    Returns
    -------
    ndarray, shape (n + 1,)
    """
    if not (step_size > 0.0 and math.isfinite(step_size)):
        raise ValueError(f"step_size = {step_size} must be positive and finite")
    if not stop_time >= start_time:
        raise ValueError(f"stop_time = {stop_time} is before start_time = {start_time}")
    span = (stop_time - start_time) / step_size
    # A stop time within rounding of a grid point ends there, not a hair after.
    steps = max(0, math.ceil(span - 1e-9))
    times = start_time + np.arange(steps + 1) * step_size
    if steps:  # as the master: min(t0 + n h, stop)
        times[-1] = min(times[-1], stop_time)
    return times


def _plant_outputs(plant: PlantModel, params: Mapping[str, float]
                   ) -> Callable[[Sequence[float]], dict[str, float]]:
    def outputs(x: Sequence[float]) -> dict[str, float]:
        values = dict(zip(plant.states, x))
        values["px"], values["py"] = plant.output(x, params)
        return values
    return outputs


def _wiring(plant: PlantModel, law: ControlLaw) -> list[int]:
    """Indices of the law outputs that feed the plant inputs, by name."""
    names = [out.name for out in law.outputs]
    missing = [u for u in plant.inputs if u not in names]
    if missing:
        raise ValueError(f"{type(law).__name__} has no output {missing[0]!r} for the "
                         f"{plant.name} input of that name")
    return [names.index(u) for u in plant.inputs]


def sampled_loop(plant: PlantModel, plant_params: Mapping[str, float],
                 x0: Sequence[float], law: ControlLaw, step_size: float, stop_time: float,
                 *, start_time: float = 0.0, order: Order = "gauss-seidel",
                 accumulate: bool = False, initial_exchange: bool = True) -> LoopResult:
    """Run the sampled closed loop of ``law`` and ``plant`` in-process.

    At ``t_0`` the law is evaluated at the start state: its outputs
    ``u_0`` and the rate ``hold_0`` of its internal states. Each step
    ``[t_k, t_k+1]`` then, as the FMUs under our master:

    * the plant holds ``u_k`` and is integrated with
      :func:`~pathfollow.plants.step_held` (``PlantSlave.do_step``);
    * the law's states advance with ``hold_k`` held,
      ``z_k+1 = law.advance(z_k, hold_k, h)``, and the law is evaluated at
      ``t_k + h`` with ``z_k+1`` and its inputs of the step
      (``ControllerSlave.do_step``): the plant state ``x_k+1`` just reached
      (``gauss-seidel``: the plant steps first, the controller reads it) or
      ``x_k`` (``jacobi``: every input is set at the start of the step).
      That evaluation gives ``u_k+1`` and ``hold_k+1``.

    Parameters
    ----------
    plant : PlantModel
        The plant.
    plant_params : mapping
        Its physical parameters (``wheelbase``, ...); missing ones take the
        defaults.
    x0 : sequence of float, shape (n,)
        Plant state at the start time.
    law : ControlLaw
        The built law. Evaluating it may update its warm starts (the
        closest point on the path), as in the FMU: pass a fresh instance for
        a run that must not depend on earlier ones.
    step_size : float
        Communication step ``h``.
    stop_time : float
        End of the run; the last step is shortened to end there.
    start_time : float, optional
        ``t_0`` (default 0).
    order : {"gauss-seidel", "jacobi"}, optional
        The master's stepping order (default ``"gauss-seidel"``).
    accumulate : bool, optional
        False (default, our master): time on the integer grid
        ``t_k = t_0 + k h`` (:func:`time_grid`). True: ``t_k+1 = t_k + h`` in
        floating point, every step of size ``h`` and as many as the grid has
        (ecos, fmpy's ``simulate_ssp``), so a reference ``step(t - 10)``
        switches where those engines switch.
    initial_exchange : bool, optional
        True (default, our master): outputs are exchanged at
        initialization, so the plant holds ``u_0 = law(x_0)`` over the first
        step. False: every connector keeps its start value 0.0 until the end
        of the first step (fmpy's ``simulate_ssp``): the plant holds zero
        inputs over it and the law's evaluations up to the first step see
        zero plant outputs.

    Returns
    -------
    LoopResult
        One row per communication point reached. A failure (the plant's
        rates growing without bound, a law that cannot be evaluated, a
        non-finite value) ends the loop with ``failure`` set, as an FMU
        failing its step ends the master's run.

    Raises
    ------
    ValueError
        For a bad grid or order, or a law without outputs for the plant's
        inputs.
    """
    if order not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"order = {order!r} is not 'gauss-seidel' or 'jacobi'")
    grid = time_grid(start_time, stop_time, step_size)
    params = {**plant.default_params(), **plant_params}
    outputs_of = _plant_outputs(plant, params)
    commands = _wiring(plant, law)
    names = tuple(law.inputs)

    def law_inputs(x: Sequence[float] | None) -> list[float]:
        if x is None:  # a connector never written: its start value
            return [0.0] * len(names)
        values = outputs_of(x)
        return [values[name] for name in names]

    x = [float(v) for v in x0]
    z = list(law.initial_state())
    # What the law's input connectors hold; None: still at their start value.
    seen: list[float] | None = x if initial_exchange else None
    first = law.evaluate(float(grid[0]), law_inputs(seen), z)
    rows_t, rows_x, rows_u, rows_z, warnings = [float(grid[0])], [x], [first.values], [z], []
    failure = _bad(first, float(grid[0]))
    if first.warning:
        warnings.append((0, first.warning))
    u = [first.values[i] for i in commands] if initial_exchange else [0.0] * len(commands)
    hold = first.hold
    issued = first.values
    t = float(grid[0])
    for k in range(len(grid) - 1):
        if failure:
            break
        if accumulate:
            h = float(step_size)
        else:
            t = float(grid[k])
            h = float(grid[k + 1]) - t
        try:
            x_next = step_held(plant, t, x, u, params, h)
        except (ArithmeticError, ValueError) as error:
            failure = f"plant: integration failed at t = {t:.6g}: {error}"
            break
        if not all(math.isfinite(v) for v in x_next):
            failure = f"plant: state became non-finite in [{t:.6g}, {t + h:.6g}]"
            break
        # gauss-seidel: the controller reads the state the plant just
        # reached; jacobi: it was given the state of the start of the step.
        if order == "gauss-seidel":
            seen = x_next
        z = law.advance(z, hold, h)
        try:
            # t + h, not grid[k + 1]: the time ControllerSlave.do_step computes; the step
            # and the outputs of the last communication point, as ControllerSlave gives them
            evaluation = law.evaluate(t + h, law_inputs(seen), z, step=h, previous=issued)
        except (ArithmeticError, ValueError) as error:
            failure = f"controller: control law failed at t = {t + h:.6g}: {error}"
            break
        failure = _bad(evaluation, t + h)
        if failure:
            break
        if evaluation.warning:
            warnings.append((k + 1, evaluation.warning))
        u = [evaluation.values[i] for i in commands]
        hold = evaluation.hold
        issued = evaluation.values
        x = x_next
        if order == "jacobi":
            seen = x_next  # copied at the end of the step, read in the next one
        rows_t.append(t + h if accumulate else float(grid[k + 1]))
        rows_x.append(x)
        rows_u.append(evaluation.values)
        rows_z.append(z)
        if accumulate:
            t = t + h
    m = len(rows_x)
    return LoopResult(
        time=np.array(rows_t), states=np.array(rows_x, dtype=float).reshape(m, len(x0)),
        outputs=np.array(rows_u, dtype=float).reshape(m, len(law.outputs)),
        law_states=np.array(rows_z, dtype=float).reshape(m, len(rows_z[0])),
        points=np.array([plant.output(r, params) for r in rows_x], dtype=float).reshape(m, 2),
        warnings=tuple(warnings), state_names=tuple(plant.states),
        output_names=tuple(out.name for out in law.outputs), failure=failure)


def _bad(evaluation: Evaluation, t: float) -> str | None:
    """The ControllerSlave's check: a non-finite output fails the step."""
    if all(math.isfinite(v) for v in evaluation.values):
        return None
    return f"controller: non-finite output at t = {t:.6g}"


def integrator_chain_rate(z: Sequence[float], hold: Sequence[float]) -> list[float]:
    """Return ``z'`` of a chain of integrators driven by the held rate.

    ``z1' = z2, ..., z_q' = hold[0]``: the dynamic extension of the DTFL
    laws (thesis (2.18), Algorithm 1), which their
    :meth:`~ControlLaw.advance` integrates exactly. A static law has
    neither states nor rates: ``[]``.

    Parameters
    ----------
    z : sequence of float, shape (q,)
    hold : sequence of float, shape (q > 0 ? 1 : 0,)

    Returns
    -------
    list of float, shape (q,)
    """
    return [*z[1:], *hold]


def continuous_loop(plant: PlantModel, plant_params: Mapping[str, float],
                    x0: Sequence[float], law: ControlLaw, times: ArrayLike, *,
                    breaks: Sequence[float] = (), rtol: float = 1e-10, atol: float = 1e-12,
                    state_rate: StateRate = integrator_chain_rate) -> np.ndarray:
    """Integrate plant and law as one continuous system with ``solve_ivp``.

    The law is applied continuously (no sampling): its ``v`` and ``omega``
    drive the plant, and its internal states follow
    ``z' = state_rate(z, hold)``. This is the limit the sampled loop
    (:func:`sampled_loop`) and the co-simulation approach as the
    communication step shrinks (STYLE item 16).

    Parameters
    ----------
    plant : PlantModel
        The plant.
    plant_params : mapping
        Its physical parameters.
    x0 : sequence of float, shape (n,)
        Plant state at ``times[0]``.
    law : ControlLaw
        The built law.
    times : array_like, shape (m,)
        Increasing times at which the state is returned.
    breaks : sequence of float, optional
        Times where the law jumps (a step of the speed reference): the
        integration restarts there, the left piece seeing the law of just
        before the jump (as the sampled loop, whose samples at the jump
        already see the new value, does for every later instant).
    rtol, atol : float, optional
        Tolerances of DOP853 (default 1e-10, 1e-12).
    state_rate : callable, optional
        ``state_rate(z, hold) -> z'``; default
        :func:`integrator_chain_rate`, the laws' dynamic extension.

    Returns
    -------
    ndarray, shape (m, n + q)
        Plant state, then the law's internal states, at ``times``.

    Raises
    ------
    ArithmeticError
        If ``solve_ivp`` fails (message included).
    """
    from scipy.integrate import solve_ivp  # only the continuous loop needs it

    times = np.asarray(times, dtype=float)
    params = {**plant.default_params(), **plant_params}
    outputs_of = _plant_outputs(plant, params)
    commands = _wiring(plant, law)
    names = tuple(law.inputs)
    n = len(plant.states)
    state = [float(v) for v in x0] + list(law.initial_state())
    edges = [times[0], *(b for b in breaks if times[0] < b < times[-1]), times[-1]]
    pieces = []
    for a, b in zip(edges[:-1], edges[1:]):
        last = b == edges[-1]

        def rhs(t, s, b=b, last=last):
            x, z = list(s[:n]), list(s[n:])
            values = outputs_of(x)
            evaluation = law.evaluate(t if last else min(t, b - 1e-12),
                                      [values[name] for name in names], z)
            u = [evaluation.values[i] for i in commands]
            return [*plant.rhs(t, x, u, params), *state_rate(z, evaluation.hold)]

        inside = times[(times >= a) & ((times < b) | last)]
        grid = np.append(inside, b) if not last else inside
        sol = solve_ivp(rhs, (a, b), state, t_eval=grid, method="DOP853", rtol=rtol,
                        atol=atol)
        if not sol.success:
            raise ArithmeticError(f"solve_ivp failed in [{a:.6g}, {b:.6g}]: {sol.message}")
        pieces.append(sol.y.T[:len(inside)])
        state = sol.y[:, -1]
    return np.vstack(pieces)
