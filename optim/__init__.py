"""dvatune optimisation: absorber tuning on top of `solver`."""

from optim.baselines import den_hartog

__all__ = ["den_hartog"]
