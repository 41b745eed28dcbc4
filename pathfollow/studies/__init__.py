"""Research code beside the application: references and studies.

``closed_loop``
    The closed loop of a law and a plant in-process, without FMUs: the
    sampled-data loop our master runs and its continuous-time limit, the
    references the co-simulation is measured against.
``robustness``
    The thesis's robustness study of a wrong wheelbase (Lemma 3.6.1,
    Fig. 3.9), run by ``benchmarks/robustness_study.py``.

The commands never import this package; benchmarks and tests do.
"""
