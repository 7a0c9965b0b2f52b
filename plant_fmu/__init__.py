"""Vessel plant of iqv-cosim: parameters, pure model functions and the plant FMU slave.

Herman, "Tracking Control for Asymmetric Underactuated Sea Vehicles in Slow Horizontal
Movement", Sensors 2025, 25, 4205.  Only relative imports are used inside this package so
that the build can vendor it into an FMU under a private, content-hashed name.
"""

#: the FMI log category under which our slaves log an error that is a divergence (a state or output that
#: left the finite range): a host classifies such a failure by category, not by the message's words
DIVERGED_LOG_CATEGORY = "iqvDiverged"
