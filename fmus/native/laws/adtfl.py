"""Native export of TrailerADTFL (controllers/atfl.py): a DynamicTransverseLaw.

The approximation (4.19) is in its derivation, and its diagnostics (the
exact decoupling matrix and both determinants) are leading values of the
chain, output after the standard ones: law_dtfl.c runs it as it is.
"""
from __future__ import annotations

from typing import Any, Mapping

from ..components import Source
from . import dtfl

__all__ = ["source"]


def source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for TrailerADTFL (the DTFL family's)."""
    return dtfl.source(law_class, params, vr)
