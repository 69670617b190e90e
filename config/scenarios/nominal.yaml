# flexlink scenario set: the thesis' single nominal arm (what the thesis tunes on).
# Keys: docs/tuning.md "Robust tuning over scenario sets". With --preset the preset is replaced.
name: nominal
description: The preset as it is, AMM, theta_d = 0.5 rad, noise-free sensors.
defaults:
  preset: link2
  model: amm
  setpoint_rad: 0.5
scenarios:
  - name: nominal
