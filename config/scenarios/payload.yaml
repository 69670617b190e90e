# flexlink scenario set: the end effector's payload from none to the preset's (0-100 %).
# payload_fraction scales the tip mass and tip inertia (and the compound inertia they come from).
name: payload
description: Payload 0, 25, 50, 75 and 100 % of the preset's, nominal otherwise.
defaults:
  preset: link2
  model: amm
  setpoint_rad: 0.5
scenarios:
  - name: payload_100
  - name: payload_0
    payload_fraction: 0.0
  - name: payload_25
    payload_fraction: 0.25
  - name: payload_50
    payload_fraction: 0.5
  - name: payload_75
    payload_fraction: 0.75
