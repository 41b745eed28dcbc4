"""Exceptions of the SSP reader, archives and master.

Every message is a single line that names the file, the element
(or archive entry) and the reason, so that a command line tool can
print ``str(error)`` as is.
"""

from __future__ import annotations

import functools
import os
import pathlib
import re

__all__ = ["ArchiveError", "SimulationError", "SystemDescriptionError"]


def _one_line(text: str) -> str:
    """Join the lines of a (schema or OS) message into one line."""
    return re.sub(r"\s*[\r\n]+\s*", " ", text).strip()


class SystemDescriptionError(ValueError):
    """An SSD or SSV file that cannot be read or used.

    Parameters
    ----------
    reason : str
        What is wrong, without the file name.
    file : str or os.PathLike, optional
        The file concerned (an ``.ssd``, ``.ssv`` or ``.ssp``); leave
        it out when `reason` names the file already.
    line : int, optional
        Line number in `file`, when known.
    element : str, optional
        Qualified element name, e.g. ``"ssd:Connection"``.

    Attributes
    ----------
    file : pathlib.Path or None
    line : int or None
    element : str or None
    reason : str
    """

    def __init__(
        self,
        reason: str,
        *,
        file: str | os.PathLike[str] | None = None,
        line: int | None = None,
        element: str | None = None,
    ) -> None:
        self.reason = _one_line(reason)
        self.file = None if file is None else pathlib.Path(file)
        self.line = line
        self.element = element
        parts = []
        if self.file is not None:
            parts.append(self.file.name if line is None else f"{self.file.name}:{line}")
        if element is not None:
            parts.append(f"<{element}>")
        super().__init__(": ".join([*parts, self.reason]))

    def __reduce__(self):  # keyword-only arguments would break pickling
        rebuild = functools.partial(
            type(self), file=self.file, line=self.line, element=self.element
        )
        return rebuild, (self.reason,)


class ArchiveError(ValueError):
    """A zip archive (``.ssp`` or ``.fmu``) that is refused.

    Parameters
    ----------
    reason : str
        What is wrong, without the archive name.
    file : str or os.PathLike
        The archive concerned.
    entry : str, optional
        Name of the offending entry, as stored in the archive.

    Attributes
    ----------
    file : pathlib.Path
    entry : str or None
    reason : str
    """

    def __init__(
        self,
        reason: str,
        *,
        file: str | os.PathLike[str],
        entry: str | None = None,
    ) -> None:
        self.reason = _one_line(reason)
        self.file = pathlib.Path(file)
        self.entry = entry
        # repr() of the entry: names may hold control characters or
        # newlines, and the message must stay one unambiguous line
        what = "" if entry is None else f" entry {entry!r}:"
        super().__init__(f"{self.file.name}:{what} {self.reason}")

    def __reduce__(self):  # keyword-only arguments would break pickling
        rebuild = functools.partial(type(self), file=self.file, entry=self.entry)
        return rebuild, (self.reason,)


class SimulationError(RuntimeError):
    """A component failed during a run (FMI status discard, error or fatal,
    or an output that is not finite).

    The message names the component, the FMI function (or the output),
    the time and the FMU's own last log message.

    Parameters
    ----------
    message : str
        The one-line message.
    component : str
        Name of the failing component.
    time : float
        Communication point at which it failed.
    variable : str, optional
        The output that was not finite, if that was the failure.
    """

    def __init__(self, message: str, *, component: str, time: float,
                 variable: str | None = None) -> None:
        super().__init__(message)
        self.component = component
        self.time = time
        self.variable = variable

    def __reduce__(self):  # keyword-only arguments would break pickling
        rebuild = functools.partial(type(self), component=self.component, time=self.time,
                                    variable=self.variable)
        return rebuild, (str(self),)
