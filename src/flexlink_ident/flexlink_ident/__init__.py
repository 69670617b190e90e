"""Identification of the flexible-link arm from recorded data (pure library, no rclpy).

Modules: :mod:`.data` (bags and CSV into one uniform record), :mod:`.frf` (Welch frequency
response, coherence, resonance/antiresonance picks, log decrement), :mod:`.parameters` (what a
fit can free and where it goes in a preset), :mod:`.simulate` (the flexlink_sim plant through a
record), :mod:`.fit` (grey-box output-error fit), :mod:`.output` (identified preset, report,
plots). The excitation signals are :mod:`flexlink_control.excitation` (the controller node
runs them, and flexlink_control sits below this package).
"""
