"""Direct adaptive control (DAC) channel step code: filters, estimator, g_p bound, control law."""
from .channel import ChannelState, init, reset, step, FAULT_INPUT, FAULT_OUTPUT

__all__ = ["ChannelState", "init", "reset", "step", "FAULT_INPUT", "FAULT_OUTPUT"]
