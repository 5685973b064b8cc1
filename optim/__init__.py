"""dvatune optimisation: absorber tuning on top of `solver`; no HTTP here."""

from optim.baselines import den_hartog
from optim.evaluate import SharedStudy
from optim.optimize import optimize
from optim.problem import DesignProblem, DesignResult, Status

__all__ = ["DesignProblem", "DesignResult", "SharedStudy", "Status", "den_hartog", "optimize"]
