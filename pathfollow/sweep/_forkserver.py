"""Imported by the fork server of local sweeps only (its first preloaded module).

Importing it makes the fork server die with the process that started it
(:func:`pathfollow.sweep.lifetime.die_with_parent`); never import it
anywhere else, where it would tie that process to its own parent.
"""
from __future__ import annotations

from .lifetime import die_with_parent

die_with_parent()
