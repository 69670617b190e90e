# Eq. 4.1 gains for the rig preset quanser_stage2 (config/quanser_stage2.yaml), found by our GA (thesis 4.2.1
# settings, config/tuning.yaml) on the batch backend, with the score that cannot reward an unstable loop:
#   nice -n 10 flexlink tune --method ga --backend batch --preset quanser_stage2 --seed 0 --out runs/tune_s2
# 725 episodes, 28 generations (stopped: best fitness changed by < 1e-4 m^2 s over 20 generations),
# best fitness 1.2004e-3 m^2 s (eq. 4.2, 2 s step to 0.5 rad), unsafe: [] (no reason).
# Measured on quanser_stage2 (AMM 2 modes; FEM 1 element agrees): tip settling (2 %) 1.00 s (FEM 0.85 s),
# rise 0.42 s, overshoot 0.50 %, hub settling 0.79 s, max tip deflection 12.8 mm, amplifier never saturated;
# the sampled loop as simulated (strain-gauge reading, one-tick delay) is linearly stable, spectral radius 0.99936.
# Kd = 0: the hub is damped by the preset's drive friction B21 = 1.5 N m s/rad (Quanser's lumped-model fit).
# With B21 = 0.3 the same gains clip the strain-gauge ADC (unsafe), with B21 = 0 they are unstable: the
# identification issue must confirm B21 before these gains go to the real arm (docs/model.md).
# Units: kp [V/rad], kd [V s/rad], kf [V s/m]. Use: --ros-args --params-file quanser_stage2_ga.yaml
/flexlink/controller:
  ros__parameters:
    kp: 15.987085266437502
    kd: 0.0
    kf: 2.0967755435627256
