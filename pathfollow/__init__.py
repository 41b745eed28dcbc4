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
    The application: scenarios, runs and their result files, figures,
    compare, validate and export.
``pathfollow.sweep``, ``pathfollow.check``
    The commands ``sweep`` and ``check`` (parameter sweeps; the component
    test kit), on the application.
``pathfollow.cli``
    The command line, over all of them.
``pathfollow.studies``
    Research beside the application (the in-process closed loop, the
    robustness study): benchmarks and tests import it, no command does.

Importing this package does no work; import the layer you need.
"""

__version__ = "0.1.0"
