"""Drive FMUs from the minimal C host of ``tests/data/c_host/host.c``.

The host is an FMI 2.0 co-simulation master in C: it ``dlopen``\\ s the FMUs'
shared libraries and runs them with no Python in its process. This
module compiles it with the system's C compiler (:mod:`native_fmus`), unzips
FMUs for it, resolves variable *names* to value references with fmpy and
parses what it prints, so that a test only speaks of names:

>>> host = build_host(tmp_path)                                  # doctest: +SKIP
>>> plant = unpack(fmus / "Counter.fmu", tmp_path, "counter")    # doctest: +SKIP
>>> loop = run_loop(host, [plant, controller], {"counter.ramp": "gain.u"},
...                 {"gain.k": 2.0}, step_size=0.1, stop_time=1.0)  # doctest: +SKIP
>>> loop.columns["gain.y"]                                       # doctest: +SKIP

The host runs with a clean environment (:func:`clean_environment`): no
``PYTHONPATH``, no ``LD_PRELOAD``, nothing of this interpreter's.
"""
from __future__ import annotations

import os
import re
import subprocess
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Sequence

import fmpy
import numpy as np
from fmpy import read_model_description
from fmpy.model_description import ModelDescription, ScalarVariable

import native_fmus

SOURCE = Path(__file__).resolve().parents[1] / "data" / "c_host" / "host.c"
FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror")

# The host's exit statuses (see host.c).
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_LOAD = 0, 1, 2, 3
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4  # fmi2Status

_SET_OPTION = {"Real": "--set", "Integer": "--set-integer", "Enumeration": "--set-integer",
               "Boolean": "--set-boolean", "String": "--set-string"}
_CHECK = re.compile(r"CHECK (\S+) status=(-?\d+) ok=([01])")
_SKIP = re.compile(r"SKIP (\S+) (\S+)")
_MAPS = re.compile(r"MAPS lines=(\d+) python=(\d+) fmu=(\d+)")
_STATE = re.compile(r"STATE (\S+) reached=([01])(?: at=(\S+) status=(-?\d+))?")
_CELL = re.compile(r"CELL (\S+) (\S+) status=(-?\d+) then=(\S+) logged=(-?\d+)")
_LOG = re.compile(r"LOG (\S+) (-?\d+) (\S+) ?(.*)")


class HostError(RuntimeError):
    """The host exited with an unexpected status; the message has its stderr."""

    def __init__(self, message: str, done: subprocess.CompletedProcess) -> None:
        super().__init__(message)
        self.returncode = done.returncode
        self.stdout = done.stdout
        self.stderr = done.stderr


def build_host(out_dir: Path, cc: str | None = None, flags: Sequence[str] = FLAGS) -> Path:
    """Compile ``host.c`` into ``out_dir/host`` and return the executable.

    Parameters
    ----------
    out_dir : Path
        Folder for the executable (created).
    cc : str, optional
        The C compiler; by default :func:`native_fmus.require_compiler`
        (which skips the test without one, or fails it under ``CI=true``).
    flags : sequence of str
        Compiler flags; warnings are errors by default.

    Returns
    -------
    Path
        The executable.

    Raises
    ------
    RuntimeError
        When the compiler fails (its output in the message).
    """
    cc = cc or native_fmus.require_compiler()
    out_dir.mkdir(parents=True, exist_ok=True)
    executable = out_dir / "host"
    command = [cc, *flags, "-I", str(native_fmus.HEADERS),
               f'-DHOST_PLATFORM="{fmpy.platform}"',
               f'-DHOST_LIBRARY_SUFFIX="{fmpy.sharedLibraryExtension}"',
               str(SOURCE), "-o", str(executable), "-ldl"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0 or done.stderr.strip():
        raise RuntimeError(f"compiling the C host failed ({' '.join(command)}):\n"
                           f"{done.stderr}")
    return executable


@dataclass(frozen=True)
class UnpackedFmu:
    """An FMU unzipped for the host, with its variables by name.

    Attributes
    ----------
    name : str
        The instance name in the host (letters, digits, underscores), the
        prefix of its variables in :func:`run_loop` (``"gain.y"``).
    directory : Path
        The unzipped FMU.
    description : ModelDescription
        fmpy's reading of its ``modelDescription.xml``.
    """

    name: str
    directory: Path
    description: ModelDescription
    variables: dict[str, ScalarVariable] = field(repr=False)

    @property
    def model_identifier(self) -> str:
        return self.description.coSimulation.modelIdentifier

    def variable(self, name: str) -> ScalarVariable:
        """The variable ``name``; KeyError naming the FMU if there is none."""
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(f"{self.name}: no variable '{name}'") from None

    def ref(self, name: str) -> str:
        """``NAME.VR`` of the variable ``name``, as the host's options take it."""
        return f"{self.name}.{self.variable(name).valueReference}"

    def names(self, causality: str, type_: str = "Real") -> list[str]:
        """The names of the variables of a causality and type, in order."""
        return [v.name for v in self.description.modelVariables
                if v.causality == causality and v.type == type_]

    def unknown_vr(self) -> int:
        """A value reference that no variable of the FMU has."""
        return max((v.valueReference for v in self.description.modelVariables), default=0) + 1

    def fmu_args(self) -> list[str]:
        """The host's ``--fmu NAME DIR MODEL_IDENTIFIER GUID``."""
        return ["--fmu", self.name, str(self.directory), self.model_identifier,
                self.description.guid]


def unpack(fmu: Path, folder: Path, name: str | None = None) -> UnpackedFmu:
    """Unzip ``fmu`` into ``folder/<name>`` and read its model description.

    Parameters
    ----------
    fmu : Path
        The ``.fmu``.
    folder : Path
        Where to unzip it (a subfolder per instance name).
    name : str, optional
        The instance name; by default the model identifier in lower case.
    """
    description = read_model_description(str(fmu))
    if description.coSimulation is None:
        raise ValueError(f"{fmu.name} is not a co-simulation FMU")
    name = name or description.coSimulation.modelIdentifier.lower()
    target = folder / name
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(target)
    return UnpackedFmu(name, target.resolve(), description,
                       {v.name: v for v in description.modelVariables})


def clean_environment() -> dict[str, str]:
    """The host's environment: a ``PATH`` and the C locale, nothing else."""
    return {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "LC_ALL": "C"}


def run_host(host: Path, args: Sequence[str], timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Run the host with ``args`` in :func:`clean_environment`; never raises on its status."""
    return subprocess.run([str(host), *args], capture_output=True, text=True, timeout=timeout,
                          env=clean_environment())


class Maps(NamedTuple):
    """The host's ``--maps`` report on its own ``/proc/self/maps``."""

    lines: int             # mappings of the process
    python: int            # mappings whose line contains "python" (any case)
    fmu: int               # mappings of the FMUs' shared libraries
    python_lines: list[str]


class LogLine(NamedTuple):
    """One FMU log message (the host's ``LOG`` lines on stderr)."""

    instance: str
    status: int
    category: str
    message: str


def _maps(stdout: str) -> Maps | None:
    found = [_MAPS.fullmatch(line) for line in stdout.splitlines()]
    found = [m for m in found if m]
    if not found:
        return None
    lines, python, fmu = map(int, found[-1].groups())
    return Maps(lines, python, fmu, [line[4:] for line in stdout.splitlines()
                                     if line.startswith("MAP ")])


def log_lines(stderr: str) -> list[LogLine]:
    """The FMU log messages the host printed to stderr."""
    found = (_LOG.fullmatch(line) for line in stderr.splitlines())
    return [LogLine(m[1], int(m[2]), m[3], m[4]) for m in found if m]


def _setting(fmu: UnpackedFmu, name: str, value: Any) -> list[str]:
    variable = fmu.variable(name)
    option = _SET_OPTION[variable.type]
    if variable.type == "Real":
        text = repr(float(value))            # round-trips exactly through strtod
    elif variable.type == "Boolean":
        text = "true" if value else "false"
    elif variable.type == "String":
        text = str(value)
    else:
        text = str(int(value))
    return [option, f"{fmu.ref(name)}={text}"]


def _split(qualified: str, fmus: Mapping[str, UnpackedFmu]) -> tuple[UnpackedFmu, str]:
    instance, dot, name = qualified.partition(".")
    if not dot or instance not in fmus:
        raise KeyError(f"'{qualified}' is not INSTANCE.VARIABLE of the FMUs "
                       f"{', '.join(fmus)}")
    return fmus[instance], name


@dataclass
class LoopResult:
    """What :func:`run_loop` got from the host.

    Attributes
    ----------
    time : ndarray
        The communication points.
    columns : dict
        ``"instance.variable"`` -> ndarray of its values, one per point.
    maps : Maps or None
        The ``--maps`` report, when asked for.
    stderr : str
        The host's standard error (the FMUs' log).
    """

    time: np.ndarray
    columns: dict[str, np.ndarray]
    maps: Maps | None
    stderr: str


def loop_args(fmus: Sequence[UnpackedFmu], connections: Mapping[str, str] | Sequence[tuple[str, str]],
              parameters: Mapping[str, Any], step_size: float, stop_time: float, *,
              outputs: Sequence[str] | None = None, start_time: float = 0.0,
              maps: bool = False) -> tuple[list[str], list[str]]:
    """The host's ``loop`` arguments and the names of its output columns (see :func:`run_loop`)."""
    by_name = {f.name: f for f in fmus}
    if len(by_name) != len(fmus):
        raise ValueError("two FMUs with one instance name")
    args = ["loop"]
    for fmu in fmus:
        args += fmu.fmu_args()
    for qualified, value in parameters.items():
        fmu, name = _split(qualified, by_name)
        args += _setting(fmu, name, value)
    pairs = connections.items() if isinstance(connections, Mapping) else connections
    for source, target in pairs:
        (out_fmu, out_name), (in_fmu, in_name) = _split(source, by_name), _split(target, by_name)
        for fmu, name in ((out_fmu, out_name), (in_fmu, in_name)):
            if fmu.variable(name).type != "Real":
                raise ValueError(f"{fmu.name}.{name}: the host connects Real variables only")
        args += ["--connect", f"{out_fmu.ref(out_name)}:{in_fmu.ref(in_name)}"]
    if outputs is None:
        outputs = [f"{f.name}.{n}" for f in fmus for n in f.names("output")]
    for qualified in outputs:
        fmu, name = _split(qualified, by_name)
        if fmu.variable(name).type != "Real":
            raise ValueError(f"{qualified}: the host records Real variables only")
        args += ["--output", fmu.ref(name)]
    args += ["--step", repr(float(step_size)), "--stop", repr(float(stop_time)),
             "--start", repr(float(start_time))]
    if maps:
        args.append("--maps")
    return args, list(outputs)


def run_loop(host: Path, fmus: Sequence[UnpackedFmu],
             connections: Mapping[str, str] | Sequence[tuple[str, str]],
             parameters: Mapping[str, Any], step_size: float, stop_time: float, *,
             outputs: Sequence[str] | None = None, start_time: float = 0.0,
             maps: bool = False) -> LoopResult:
    """Run FMUs in the host's fixed-step Gauss-Seidel loop.

    Parameters
    ----------
    host : Path
        The executable of :func:`build_host`.
    fmus : sequence of UnpackedFmu
        The FMUs in stepping order (for the loop of ``ssp/master.py``: the
        plant, then the controller that reads it).
    connections : mapping or sequence of pairs
        ``"from.output" -> "to.input"`` (Real variables, by name).
    parameters : mapping
        ``"instance.variable" -> value``, set before initialization with the
        setter of the variable's type.
    step_size, stop_time, start_time : float
        The communication step and the time span.
    outputs : sequence of str, optional
        The Real variables recorded (``"instance.variable"``); by default every
        Real output of every FMU.
    maps : bool
        Ask the host for its ``/proc/self/maps`` report (:class:`Maps`).

    Returns
    -------
    LoopResult

    Raises
    ------
    HostError
        When the host does not exit 0 (a failed FMI call, a usage or load error).
    KeyError, ValueError
        For a name that is not a variable, a variable that is not Real.
    """
    args, names = loop_args(fmus, connections, parameters, step_size, stop_time,
                            outputs=outputs, start_time=start_time, maps=maps)
    done = run_host(host, args)
    if done.returncode != EXIT_OK:
        raise HostError(f"the C host exited {done.returncode}:\n{done.stderr}", done)
    lines = [line for line in done.stdout.splitlines() if not line.startswith("MAP")]
    header = lines[0].split(",")
    if header[0] != "time" or len(header) != len(names) + 1:
        raise HostError(f"unexpected header {lines[0]!r}", done)
    table = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    table = table.reshape(len(lines) - 1, len(names) + 1)
    return LoopResult(table[:, 0], {n: table[:, k + 1] for k, n in enumerate(names)},
                      _maps(done.stdout), done.stderr)


class Check(NamedTuple):
    """One lifecycle check: the fmi2Status involved and whether it behaved."""

    status: int
    ok: bool


@dataclass
class LifecycleResult:
    """What :func:`run_lifecycle` got from the host.

    Attributes
    ----------
    checks : dict
        Check name -> :class:`Check`, in the host's order (see host.c).
    skipped : dict
        Check name -> the reason it was not run (``no-input``, ...).
    returncode : int
        0 when every check behaved, 1 when one did not (2, 3: see host.c).
    maps : Maps or None
        The ``--maps`` report, when asked for.
    stdout, stderr : str
        The host's output.
    """

    checks: dict[str, Check]
    skipped: dict[str, str]
    returncode: int
    maps: Maps | None
    stdout: str
    stderr: str

    def failed(self) -> dict[str, Check]:
        """The checks that did not behave."""
        return {name: c for name, c in self.checks.items() if not c.ok}


def lifecycle_args(fmu: UnpackedFmu, input_name: str | None, parameter_name: str, *,
                   parameter_values: tuple[float, float] | None = None,
                   input_value: float | None = None, parameters: Mapping[str, Any] | None = None,
                   outputs: Sequence[str] | None = None, steps: int = 3,
                   step_size: float = 0.1, invalid: tuple[str, float] | None = None,
                   maps: bool = False) -> list[str]:
    """The host's ``lifecycle`` arguments (see :func:`run_lifecycle`)."""
    parameter = fmu.variable(parameter_name)
    if parameter.type != "Real":
        raise ValueError(f"{fmu.name}.{parameter_name}: the parameter must be Real")
    if parameter_values is None:
        start = float(parameter.start or 0.0)
        parameter_values = (1.25 * start, 1.5 * start) if start else (0.5, 0.75)
    args = ["lifecycle", *fmu.fmu_args()]
    for name, value in (parameters or {}).items():
        args += _setting(fmu, name, value)
    p1, p2 = (repr(float(p)) for p in parameter_values)
    args += ["--parameter", f"{fmu.ref(parameter_name)}={p1},{p2}"]
    args += _probe_args(fmu, input_name, input_value, outputs)
    args += ["--steps", str(steps), "--step", repr(float(step_size))]
    if invalid is not None:
        name, value = invalid
        if fmu.variable(name).type != "Real":
            raise ValueError(f"{fmu.name}.{name}: the invalid parameter must be Real")
        args += ["--invalid", f"{fmu.ref(name)}={float(value)!r}"]
    if maps:
        args.append("--maps")
    return args


def _probe_args(fmu: UnpackedFmu, input_name: str | None, input_value: float | None,
                outputs: Sequence[str] | None) -> list[str]:
    """``--input`` (start + 0.5 by default), ``--output`` (all by default), ``--bad-vr``."""
    args = []
    if input_name is not None:
        variable = fmu.variable(input_name)
        if variable.type != "Real" or variable.causality != "input":
            raise ValueError(f"{fmu.name}.{input_name} is not a Real input")
        if input_value is None:
            input_value = float(variable.start or 0.0) + 0.5
        args += ["--input", f"{fmu.ref(input_name)}={float(input_value)!r}"]
    for name in outputs if outputs is not None else fmu.names("output"):
        args += ["--output", fmu.ref(name)]
    return args + ["--bad-vr", str(fmu.unknown_vr())]


def run_lifecycle(host: Path, fmu: UnpackedFmu, input_name: str | None, parameter_name: str,
                  *, parameter_values: tuple[float, float] | None = None,
                  input_value: float | None = None, parameters: Mapping[str, Any] | None = None,
                  outputs: Sequence[str] | None = None, steps: int = 3,
                  step_size: float = 0.1, invalid: tuple[str, float] | None = None,
                  maps: bool = False) -> LifecycleResult:
    """Run the host's lifecycle checks on one FMU.

    Parameters
    ----------
    host : Path
        The executable of :func:`build_host`.
    fmu : UnpackedFmu
        The FMU.
    input_name : str or None
        A Real input, set to ``input_value`` before every step and to NaN for
        the ``nan_`` checks; None for an FMU without one (those are skipped).
    parameter_name : str
        A Real parameter that the outputs depend on: the two instances get
        ``parameter_values`` (P1, P2) and must then differ.
    parameter_values : (float, float), optional
        By default 1.25 and 1.5 times its start value (0.5, 0.75 for a start of 0).
    input_value : float, optional
        By default its start value plus 0.5.
    parameters : mapping
        Further variable name -> value, set in every initialization.
    outputs : sequence of str, optional
        The Real outputs compared; by default all of them.
    steps, step_size : int, float
        The steps of each run (N) and their size (H).
    invalid : (str, float), optional
        A Real parameter and a value of it that the FMU must refuse: an
        initialization with it then fails at ``fmi2ExitInitializationMode``
        with fmi2Error, and the instance reset runs as a fresh one (the
        ``invalid_`` checks).
    maps : bool
        Ask for the ``/proc/self/maps`` report.

    Returns
    -------
    LifecycleResult
        ``checks`` maps each check to ``(status, ok)``.

    Raises
    ------
    HostError
        For a usage or load error (exit 2 or 3), or output without checks.
    """
    args = lifecycle_args(fmu, input_name, parameter_name, parameter_values=parameter_values,
                          input_value=input_value, parameters=parameters, outputs=outputs,
                          steps=steps, step_size=step_size, invalid=invalid, maps=maps)
    done = run_host(host, args)
    if done.returncode in (EXIT_USAGE, EXIT_LOAD):
        raise HostError(f"the C host exited {done.returncode}:\n{done.stderr}", done)
    checks, skipped = {}, {}
    for line in done.stdout.splitlines():
        if m := _CHECK.fullmatch(line):
            checks[m[1]] = Check(int(m[2]), m[3] == "1")
        elif m := _SKIP.fullmatch(line):
            skipped[m[1]] = m[2]
    if not checks:
        raise HostError(f"the C host printed no checks (exit {done.returncode}):\n"
                        f"{done.stderr}", done)
    return LifecycleResult(checks, skipped, done.returncode, _maps(done.stdout),
                           done.stdout, done.stderr)


STATES = ("instantiated", "initializationMode", "stepComplete", "stepFailed", "terminated",
          "error")
"""The FMI 2.0 co-simulation states the host's ``matrix`` brings an FMU to, in its order."""


class Cell(NamedTuple):
    """One call of the matrix: the fmi2Status it returned, the state it left the FMU in and
    the worst status of what the FMU logged in it (-1: nothing)."""

    status: int
    then: str  # a name of STATES, or "unknown"
    logged: int


@dataclass
class MatrixResult:
    """What :func:`run_matrix` got from the host.

    Attributes
    ----------
    cells : dict
        ``(state, function)`` -> :class:`Cell`, for every state reached and
        every function the host calls (``"fmi2DoStep"``, ...).
    unreached : dict
        State -> ``(function, status)``: the call that went otherwise on the
        way there (``("fmi2ExitInitializationMode", 3)`` for parameters the
        FMU refuses).
    returncode : int
        0, or 1 when the FMU returned fmi2Fatal (the matrix ends there).
    stdout, stderr : str
        The host's output (the FMUs' log on stderr).
    """

    cells: dict[tuple[str, str], Cell]
    unreached: dict[str, tuple[str, int]]
    returncode: int
    stdout: str
    stderr: str

    def functions(self) -> list[str]:
        """The functions called, in the host's order."""
        return list(dict.fromkeys(function for _, function in self.cells))


def run_matrix(host: Path, fmu: UnpackedFmu, input_name: str, *,
               input_value: float | None = None, parameters: Mapping[str, Any] | None = None,
               outputs: Sequence[str] | None = None, step_size: float = 0.1,
               timeout: float = 300.0) -> MatrixResult:
    """Call every FMI function in every state of the co-simulation state machine.

    Parameters
    ----------
    host : Path
        The executable of :func:`build_host`.
    fmu : UnpackedFmu
        The FMU.
    input_name : str
        A Real input: ``input_value`` (start + 0.5 by default) before the
        initialization ends and in ``fmi2SetReal``, NaN for the step that
        brings the FMU to stepFailed.
    parameters : mapping
        Variable name -> value, set before ``fmi2EnterInitializationMode``
        (parameters the FMU refuses leave the states after initialization
        unreached).
    outputs : sequence of str, optional
        The Real outputs ``fmi2GetReal`` reads; by default all of them.
    step_size : float
        The step of ``fmi2DoStep``.

    Returns
    -------
    MatrixResult

    Raises
    ------
    HostError
        For a usage or load error (exit 2 or 3), or output without cells.
    """
    args = ["matrix", *fmu.fmu_args()]
    for name, value in (parameters or {}).items():
        args += _setting(fmu, name, value)
    args += _probe_args(fmu, input_name, input_value, outputs)
    args += ["--step", repr(float(step_size))]
    done = run_host(host, args, timeout=timeout)
    if done.returncode in (EXIT_USAGE, EXIT_LOAD):
        raise HostError(f"the C host exited {done.returncode}:\n{done.stderr}", done)
    cells, unreached = {}, {}
    for line in done.stdout.splitlines():
        if m := _CELL.fullmatch(line):
            cells[m[1], m[2]] = Cell(int(m[3]), m[4], int(m[5]))
        elif (m := _STATE.fullmatch(line)) and m[2] == "0":
            unreached[m[1]] = (m[3], int(m[4]))
    if not cells:
        raise HostError(f"the C host printed no cells (exit {done.returncode}):\n"
                        f"{done.stderr}", done)
    return MatrixResult(cells, unreached, done.returncode, done.stdout, done.stderr)
