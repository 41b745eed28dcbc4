"""Run our packed systems in the other SSP tools: fmpy's simulate_ssp, ecos.

Both run an ``.ssp`` unchanged, but each reads parameters its own way:

* ecos applies component-level ``ssd:ParameterBinding``s, and only those
  whose set it is told by name at ``init`` (ours are named ``scenario``);
* fmpy's ``simulate_ssp`` ignores the SSD's bindings unless handed a
  parameter set with system-qualified names (``plant.x0``), cannot set
  String parameters (it raises) and turns the Boolean ``"false"`` into
  True. :func:`fmpy_parameter_set` builds the set it can use.

Both step Jacobi-style and accumulate time (``t += h``).
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

__all__ = ["fmpy_parameter_set", "run_simulate_ssp", "run_ecos"]


def fmpy_parameter_set(ssp: str | os.PathLike, set_name: str = "scenario"):
    """Return the ParameterSet ``simulate_ssp`` needs, built from the SSD.

    Component-level parameters get qualified names (``plant.x0``); String
    parameters are dropped (``simulate_ssp`` cannot set them, so those
    variables keep their FMU defaults) and Boolean literals converted.

    Parameters
    ----------
    ssp : path-like
        The ``.ssp`` archive (or ``.ssd`` file).
    set_name : str
        Name of the parameter set to take.

    Returns
    -------
    fmpy.ssp.ssd.ParameterSet
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    ssd = read_ssd(str(ssp))
    out = ParameterSet(name=set_name)

    def add(prefix: str, bindings) -> None:
        for binding in bindings:
            for values in binding.parameterValues:
                if values.name != set_name:
                    continue
                for p in values.parameters:
                    if p.type == "String":
                        continue
                    value = p.value
                    if p.type == "Boolean":
                        value = value.strip().lower() in ("true", "1")
                    out.parameters.append(Parameter(name=prefix + p.name, type=p.type,
                                                    value=value))

    add("", ssd.system.parameterBindings)  # already qualified
    for element in ssd.system.elements:
        add(element.name + ".", element.parameterBindings)
    return out


def run_simulate_ssp(ssp: str | os.PathLike, steps: int, step_size: float,
                     set_name: str = "scenario") -> np.ndarray:
    """Run an ``.ssp`` with fmpy's ``simulate_ssp`` for exactly ``steps`` steps.

    Returns its structured array: ``steps`` rows, the ``time`` column the
    START of each step, the values those at its end (there is no t0 row).
    """
    from fmpy.ssp.simulation import simulate_ssp

    # it accumulates time and loops while t < stop: stop half a step early
    return simulate_ssp(str(ssp), start_time=0.0, stop_time=(steps - 0.5) * step_size,
                        step_size=step_size, parameter_set=fmpy_parameter_set(ssp, set_name))


@contextlib.contextmanager
def _environment(name: str, value: str) -> Iterator[None]:
    """Set an environment variable (also seen by native code) for a while."""
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            del os.environ[name]
        else:
            os.environ[name] = old


def run_ecos(ssp: str | os.PathLike, columns: Sequence[str], steps: int, step_size: float,
             tmp: str | os.PathLike, parameter_set: str | None = "scenario",
             record: bool = True) -> tuple[list[str], np.ndarray]:
    """Run an ``.ssp`` in ecos; return ``(columns, rows)`` like our results.

    Parameters
    ----------
    ssp : path-like
        The archive.
    columns : sequence of str
        ``component.variable`` names to record (``time`` is added first).
    steps : int
        Number of steps (``step()`` calls; ``step_until`` may stop one short).
    step_size : float
        Communication step.
    tmp : path-like
        Temporary folder for ecos (it leaves a copy of the SSP there).
    parameter_set : str or None
        Name of the parameter set ecos applies.
    record : bool
        Record every row (else only the last, after one ``step(steps)``).

    Returns
    -------
    columns : list of str
    rows : ndarray, shape (steps + 1, len(columns)) or (1, len(columns))
    """
    from ecospy import EcosSimulation

    names = [c for c in columns if c != "time"]
    ids = [c.replace(".", "::", 1) for c in names]
    rows = []
    with _environment("TMPDIR", str(tmp)):
        with EcosSimulation(step_size, ssp_path=str(ssp)) as sim:
            if not sim.init(parameter_set=parameter_set):
                raise RuntimeError(f"{Path(ssp).name}: ecos could not initialize")
            if record:
                rows.append([sim.get_time(), *(sim.get_real(i) for i in ids)])
                for _ in range(steps):
                    sim.step()
                    rows.append([sim.get_time(), *(sim.get_real(i) for i in ids)])
            else:
                sim.step(steps)
                rows.append([sim.get_time(), *(sim.get_real(i) for i in ids)])
            sim.terminate()
    return ["time", *names], np.array(rows, dtype=float)
