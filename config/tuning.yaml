# flexlink gain tuning (thesis 4.2, 4.3): optimizer, episode and fitness settings.
# SI units in every key name. "ASSUMED" marks values the thesis does not give (docs/tuning.md).
# Read by flexlink_tuning.settings.load_tuning_settings(); unknown keys are refused.

episode:
  preset: quanser_stage2         # physical preset: the rig as built (config/quanser_stage2.yaml); the thesis' simulated arm is link2 (--preset link2)
  model: amm                     # ModelConfig(model=...): assumed-mode model (thesis 3.2)
  setpoint_rad: 0.5              # thesis 4.3: theta_d = 0.5 rad (L theta_d = 0.11 m)
  duration_s: 2.0                # thesis 4.3: T = 2 s in eq. 4.2
  dt_s: 0.001                    # 1 kHz control rate (the board's sample period)

fitness:
  overshoot_weight: 10.0         # eq. 4.2: K = 10 above the target
  undershoot_weight: 1.0         # eq. 4.2: K = 1 at or below the target
  penalty_m2s: 1.0               # ASSUMED: score of a stopped (unsafe) episode, + remaining-time share
  current_limit_hold_s: 0.5      # ASSUMED: amplifier saturated this long without a break = unsafe
  # more unsafe rules (flexlink_tuning.scoring, docs/tuning.md): a score cannot reward an unstable loop
  saturation_duty_max: 0.25      # ASSUMED: saturated on more than 25 % of the ticks = unsafe
  late_saturation_duty_max: 0.01 # ASSUMED: saturated on more than 1 % of the final window = limit cycle
  final_window_fraction: 0.25    # ASSUMED: final window = last 25 % of the episode (and the 25 % before)
  oscillation_floor_m: 2.0e-4    # ASSUMED: oscillation below 0.2 mm RMS is not judged (~30 ADC steps)
  oscillation_growth_max: 0.9    # ASSUMED: final-window oscillation >= 0.9 x the window before = unsafe

ga:                              # thesis 4.2.1 / 4.3
  population: 50
  bounds: [[0.0, 20.0], [0.0, 5.0], [0.0, 20.0]]   # Kp [V/rad], Kd [V s/rad], Kf [V s/m]
  keep_fraction: 0.5             # "first half of members with better fitness values"
  crossover_rate: 0.9
  blend_c: 0.8                   # eq. 4.3/4.4
  mutation_rate: 0.1
  mutation_max: [0.8, 0.9, 1.0]  # eq. 4.5 maximum changes of Kp, Kd, Kf
  max_generations: 100
  tolerance: 1.0e-4              # best-fitness change [m^2 s] ...
  stall_generations: 20          # ASSUMED: ... over this many generations stops the run

bfo:                             # thesis 4.2.2 / 4.3, Passino 2002
  bacteria: 50
  bounds: [[0.0, 20.0], [0.0, 5.0], [0.0, 20.0]]
  n_chemotactic: 10
  n_swim: 4
  n_reproduction: 2
  n_elimination: 2
  p_ed: 0.25
  step_fraction: 0.005           # ASSUMED: C = 0.005 x range = 0.1 for Kp, Kf (Passino's C = 0.1), 0.025 for Kd
  swarming: false                # eq. 4.7 off, as in the thesis
  d_attract: 0.1                 # Passino 2002
  w_attract: 0.2
  h_repellent: 0.1
  w_repellent: 10.0
