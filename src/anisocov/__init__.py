"""anisocov: multi-robot dynamic coverage with anisotropic sensing and collision avoidance.

Implements (and corrects) Panagou, Stipanovic and Voulgaris, "Distributed dynamic coverage and
avoidance control under anisotropic sensing". See docs/ for the model and the errata.
"""

__version__ = "0.1.0"
