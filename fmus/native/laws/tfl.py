"""Native export of the fixed-speed TFL laws (controllers/tfl.py; runtime/law_tfl.c)."""
from __future__ import annotations

from typing import Any, Mapping

from ..components import Source, define, int_array, path_law_source

__all__ = ["source", "constants"]


def constants(law: Any, vr: Mapping[str, int]) -> str:
    """What law_tfl.c reads: relative degree, gain convention and gains, output heading."""
    r = law.relative_degree
    plant = law.plant
    heading = plant.heading if plant.output_heading is None else plant.output_heading
    return "".join([define("RELATIVE_DEGREE", r), define("GAIN_SIGN", f"({law.gain_sign})"),
                    define("OUTPUT_HEADING", heading),
                    int_array("GAIN_VRS", [vr[f"k{i + 1}"] for i in range(r)])])


def source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for a TransverseFeedbackLaw."""
    return path_law_source(law_class, params, vr, "law_tfl.c", constants)
