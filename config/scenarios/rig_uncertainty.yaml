# flexlink scenario set: the arms a user may really have (issue 19's ranges).
# payload 0-100 % of the preset's, link stiffness (Young's modulus) x 0.6-1.4, every damping value
# of the preset x 0.5-2, 0-2 ticks of extra command delay, AMM vs FEM, seeded sensor noise,
# setpoint 0.25 / 0.5 / 1.0 rad: each range at its ends one at a time, then corner combinations.
# The first scenario is the nominal one (what a nominal tuning sees). The ranges are ASSUMED
# (the thesis gives no tolerances; docs/tuning.md).
name: rig_uncertainty
description: 20 scenarios over payload, stiffness, damping, delay, beam model, noise and setpoint.
defaults:
  preset: link2
  model: amm
  setpoint_rad: 0.5
scenarios:
  - name: nominal
  - name: payload_0
    payload_fraction: 0.0
  - name: payload_50
    payload_fraction: 0.5
  - name: stiffness_0.6
    stiffness_scale: 0.6
  - name: stiffness_1.4
    stiffness_scale: 1.4
  - name: damping_0.5
    damping_scale: 0.5
  - name: damping_2
    damping_scale: 2.0
  - name: delay_1
    command_delay_ticks: 1
  - name: delay_2
    command_delay_ticks: 2
  - name: fem
    model: fem
  - name: noise_1
    noise_seed: 1
  - name: noise_2
    noise_seed: 2
  - name: setpoint_0.25
    setpoint_rad: 0.25
  - name: setpoint_1.0
    setpoint_rad: 1.0
  - name: soft_light
    stiffness_scale: 0.6
    payload_fraction: 0.0
  - name: soft_heavy_low_damping
    stiffness_scale: 0.6
    damping_scale: 0.5
  - name: stiff_light_delay_2
    stiffness_scale: 1.4
    payload_fraction: 0.0
    command_delay_ticks: 2
  - name: fem_soft_delay_1
    model: fem
    stiffness_scale: 0.8
    damping_scale: 0.5
    command_delay_ticks: 1
  - name: far_low_damping_delay_1
    setpoint_rad: 1.0
    damping_scale: 0.5
    command_delay_ticks: 1
  - name: near_light_noise_stiff
    setpoint_rad: 0.25
    payload_fraction: 0.25
    stiffness_scale: 1.2
    noise_seed: 3
