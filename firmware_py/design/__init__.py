"""Design-time tools that build firmware images (may use scipy; never runs on the vehicle)."""
from .diophantine import DesignError, DiophantineSolution, find_hk
from .image import ChannelImage, ChannelSpec, build_image
from .polynomials import butterworth

__all__ = ["DesignError", "DiophantineSolution", "find_hk", "ChannelImage", "ChannelSpec", "build_image",
           "butterworth"]
