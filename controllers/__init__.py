"""Path geometry and path-following control laws (thesis chapters 2-3).

The laws are plain Python objects; :mod:`pathfollow.fmus` turns them into FMUs
(its registry lists them).
"""
from .errors import ExpressionError, ParameterError, PathError
from .expressions import parse_expression
from .law import ControlLaw, Evaluation, LawOutput, LawParameter
from .lie import Linearization, TransversalChain, lie_derivative, linearize, transversal_chain
from .paths import Path, PathSpec, Projection
from .path_law import Command, PathFollowingLaw
# Every module is imported with the package, none lazily: an FMU runs its
# own copy of this package from the folder it was unpacked to, which a
# master may delete after the run; a submodule first imported later in the
# same process would then not be found.
from . import approximation, implicitization  # noqa: F401  (chapter 5 forms)
from .dtfl import CarDTFL, DynamicTransverseLaw, UnicycleDTFL
from .tfl import CarTFL, TransverseFeedbackLaw, UnicycleTFL
from .atfl import TrailerADTFL, TrailerATFL
from .tracking import UnicycleTracking
from .sliding_mode import UnicycleSlidingMode
from .pursuit import CarPurePursuit, CarStanley

__all__ = ["CarDTFL", "CarPurePursuit", "CarStanley", "CarTFL", "Command", "ControlLaw",
           "DynamicTransverseLaw", "Evaluation", "ExpressionError", "LawOutput",
           "LawParameter", "Linearization", "ParameterError", "Path", "PathError",
           "PathFollowingLaw", "PathSpec", "Projection", "TrailerADTFL", "TrailerATFL",
           "TransversalChain", "TransverseFeedbackLaw", "UnicycleDTFL", "UnicycleSlidingMode",
           "UnicycleTFL", "UnicycleTracking", "lie_derivative", "linearize",
           "parse_expression", "transversal_chain"]
