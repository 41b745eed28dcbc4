"""pathfollow-fmu: path-following control of planar mobile robots as FMI 2.0 FMUs.

The import names of the project, in layers (each imports only those below it):

``pathfollow.plants``
    Kinematic plant models (folder ``plants/``).
``pathfollow.controllers``
    Path geometry and control laws (folder ``controllers/``).
``pathfollow.fmus``
    The registry of FMUs, their pythonfmu adapters and the build (``fmus/``).
``pathfollow.ssp``
    The generic SSP 1.0 layer: parse, validate, pack, and our fmpy-based
    master (``ssp/``, which also holds the scenario ``.ssd`` files). It
    imports nothing of the others.
``pathfollow`` itself
    The application: the command line (:mod:`pathfollow.cli`), scenarios,
    result files and plots, the in-process closed loop.

Importing this package does no work; import the layer you need.
"""

__version__ = "0.1.0"
