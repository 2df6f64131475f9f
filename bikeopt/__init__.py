"""bikeopt: identification of bicycle rider control with CasADi and IPOPT.

The package implements the pipeline of the master thesis "Rider control identification in
cycling taking into account steer torque feedback and sensorial delays": the Whipple-Carvallo
bicycle, neuromuscular dynamics, sensory delays, rider models with a delay-compensating
predictor, non-parametric FIR identification and the gray-box fit with uncertainty.
"""

__version__ = "0.1.0"
