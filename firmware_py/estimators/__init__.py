"""On-line parameter estimators for the DAC channel: the Hopfield network and RLS (baseline).

Both follow one interface: ``init(image, dtype) -> state``, ``reset(state)``,
``update(state, t_mat, c_vec, phi, x)`` (advance one sample; the Hopfield network uses the weight
matrix and bias, RLS the regressor and target), the estimate in ``state.theta``.
"""
from . import hopfield, rls

__all__ = ["hopfield", "rls"]
