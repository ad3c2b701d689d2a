"""cgavs: visual servoing with reflectional symmetries and Conformal Geometric Algebra.

Offline batch tools after Carbajal-Espinosa et al., "Visual Servoing and Robust Object
Manipulation Using Symmetries and Conformal Geometric Algebra": stereo calibration,
symmetry-line estimation and CGA triangulation of references, and simulation of
sliding-mode pose-tracking controllers on serial manipulators modelled with motors.
"""

__version__ = "0.1.0"
