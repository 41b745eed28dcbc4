"""The stepping order of a system: direct feedthrough and algebraic loops.

One decision serves the master (which steps the components in this order)
and the validator (which refuses, before any run, a system the master
would refuse), so ``pathfollow validate`` and ``pathfollow run`` agree.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Sequence

from .errors import SystemDescriptionError

__all__ = ["AlgebraicLoopError", "dependency_order", "has_feedthrough"]


class AlgebraicLoopError(SystemDescriptionError):
    """Components whose outputs depend on their inputs feed each other in a cycle.

    Attributes
    ----------
    components : tuple of str
        The components left unordered (those in or behind the cycle).
    """

    def __init__(self, components: Sequence[str], file: Path | None = None) -> None:
        self.components = tuple(components)
        super().__init__(f"algebraic loop between components {', '.join(self.components)}",
                         file=file)

    def __reduce__(self):  # keyword-only arguments would break pickling
        return type(self), (self.components, self.file)


def has_feedthrough(model_description: Any) -> bool:
    """Whether some output of an FMU depends directly on an input.

    Parameters
    ----------
    model_description : fmpy.model_description.ModelDescription
        The FMU's model description (``outputs``: its ModelStructure).

    Returns
    -------
    bool
        True when an output declares a dependency, or declares none at all
        (FMI 2.0: it then depends on every input).
    """
    for unknown in model_description.outputs:
        if unknown.dependencies is None or unknown.dependencies:
            return True
    return False


def dependency_order(names: Sequence[str], feedthrough: Sequence[bool],
                     links: Iterable[tuple[int, int]], file: Path | None = None) -> list[int]:
    """Order components so that each one with direct feedthrough follows its sources.

    Components whose outputs do not depend on their inputs (the plants) can
    step first whatever feeds them; a feedthrough component must wait for
    every component it reads from. Among the ready ones the first in system
    order goes first, so the order is deterministic.

    Parameters
    ----------
    names : sequence of str
        Component names, in system order.
    feedthrough : sequence of bool
        Per component: whether an output depends directly on an input.
    links : iterable of (int, int)
        ``(source, target)`` component indices of each connection.
    file : pathlib.Path, optional
        The SSD, named in the error.

    Returns
    -------
    list of int
        Component indices in stepping order.

    Raises
    ------
    AlgebraicLoopError
        When feedthrough components feed each other in a cycle.
    """
    n = len(names)
    needs: dict[int, set[int]] = {i: set() for i in range(n)}
    for source, target in links:
        if feedthrough[target] and source != target:
            needs[target].add(source)
    order: list[int] = []
    while len(order) < n:
        ready = [i for i in range(n) if i not in order and needs[i] <= set(order)]
        if not ready:
            raise AlgebraicLoopError([names[i] for i in range(n) if i not in order], file)
        order.append(ready[0])
    return order
