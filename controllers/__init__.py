"""Path geometry and path-following control laws (thesis chapters 2-3).

The laws are plain Python objects; :mod:`fmus` turns them into FMUs.
"""
from .errors import ExpressionError, ParameterError, PathError
from .expressions import parse_expression
from .law import ControlLaw, Evaluation, LawOutput, LawParameter
from .lie import TransversalChain, lie_derivative, transversal_chain
from .paths import Path, PathSpec, Projection
from .tfl import CarTFL, TransverseFeedbackLaw, UnicycleTFL

__all__ = ["CarTFL", "ControlLaw", "Evaluation", "ExpressionError", "LawOutput",
           "LawParameter", "ParameterError", "Path", "PathError", "PathSpec", "Projection",
           "TransversalChain", "TransverseFeedbackLaw", "UnicycleTFL", "lie_derivative",
           "parse_expression", "transversal_chain"]
