"""Native export of the trailer's approximate TFL (controllers/atfl.py TrailerATFL; runtime/law_atfl.c).

``mode`` and ``exact_poles`` are strings, fixed at export: the mode becomes
``ATFL_MODE`` and the exact law's gains (designed from ``exact_poles``)
constants of its printed command (``exact_command``). The chain is the TFL family's with ``r = 4`` and the
neglected ``L_g L_f^2 alpha`` as a diagnostic; the switching law's scale
``v_nominal^2 / (wheelbase hitch_length)`` is computed in C from the
(tunable) parameters, as ``_configure`` computes it.
"""
from __future__ import annotations

from typing import Any, Mapping

from ....controllers.atfl import MODES
from ..components import Source, define, path_law_source
from . import tfl

__all__ = ["source", "constants"]


def constants(law: Any, vr: Mapping[str, int]) -> str:
    """What law_atfl.c reads: law_tfl.c's, the exact law's command and the mode."""
    return "".join([tfl.constants(law, vr), tfl.command("tfl_command", law, vr),
                    tfl.command("exact_command", law, vr, exact=True),
                    *(define(f"MODE_{m.upper()}", i) for i, m in enumerate(MODES)),
                    define("ATFL_MODE", f"MODE_{law.mode.upper()}")])


def source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for TrailerATFL."""
    gains: dict[str, float] = {}

    def constants_and_gains(law: Any, vr: Mapping[str, int]) -> str:
        gains.update(tfl.designed_gains(law))
        return constants(law, vr)

    found = path_law_source(law_class, params, vr, "law_atfl.c", constants_and_gains)
    found.start_values.update(gains)
    return found
