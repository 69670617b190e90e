# flexlink preset: link 2 of the Quanser 2-DOF serial flexible link robot (the thin link).
# Thesis: "Real-Time Tip Position Control of a Flexible Link Robot" (2011), chapter 3.
# SI units in every key name. "ASSUMED" marks values the thesis does not give (see docs/model.md).
# This is the default preset of the project.
name: link2
description: Link 2, 1.27 mm spring-steel link on a maxon 118752 (20 W) motor, harmonic drive 50:1.

link:
  length_m: 0.22               # Table 3.1 (22 cm)
  width_m: 0.0381              # Table 3.1 (3.81 cm)
  thickness_m: 0.00127         # Table 3.1 (0.127 cm)
  density_kg_m3: 7850.0        # ASSUMED: 1095 spring steel (section 3.3.1), density not given
  youngs_modulus_pa: 2.0684e+11 # Table 3.3
  root_compliance_rad_nm: 0.0  # rigid clamp: the stiffness follows from the geometry, 3EI/L (calibration parameter, docs/model.md)
  # derived (not stored): rho_A = 0.37984 kg/m, I = 6.504e-12 m^4, EI = 1.3452 N m^2

motor:
  armature_resistance_ohm: 2.32      # Table 3.2
  armature_inductance_h: 0.24e-3     # Table 3.2 (0.24 mH; La/Ra = 0.10 ms)
  torque_constant_nm_a: 0.0234       # Table 3.2
  back_emf_constant_v_s_rad: 0.0234  # Table 3.2
  gear_ratio: 50.0                   # Table 3.3
  gear_efficiency: 1.0               # ASSUMED: eq. 3.6 has no drive loss (the rig presets take Quanser's 0.75)
  rotor_inertia_kg_m2: 1.03e-6       # Table 3.3 "moment of inertia at motor shaft"
  max_continuous_current_a: 1.21     # Table 3.3 (motor rating; not enforced by the model)
  mechanical_time_constant_s: 0.004  # Table 3.3 (4 ms; not used by the beam models)

hub:
  bracket_inertia_kg_m2: 444.55e-6   # Table 3.3 "drive mounting bracket"; J_h = this + N_r^2 J_m (eq. 3.5) = 3.0196e-3
  viscous_friction_nm_s_rad: 0.0     # ASSUMED: not given, default 0
  coulomb_friction_nm: 0.0           # ASSUMED: not given, default 0
  torsional_stiffness_nm_rad: 2.5    # Table 3.3; not used by the beam models (3EI/L = 18.3 N m/rad, docs/model.md)

payload:
  # Table 3.3 "moment of inertia of compounded end effector system", interpreted (ASSUMED) as the
  # inertia of link plus end effector about the hub axis: J_ee = rho_A L^3/3 + m_p L^2 + J_p.
  compound_inertia_reading: link_and_end_effector  # kept so the thesis results stay reproducible; Quanser's J22/J12 is the end effector alone (rig presets)
  compound_inertia_kg_m2: 0.0064387
  # derived: m_p = (J_ee - rho_A L^3 / 3) / L^2 = (0.0064387 - 0.0013482) / 0.0484 = 0.105176 kg
  tip_mass_kg: 0.105176
  tip_inertia_kg_m2: 0.0             # ASSUMED: J_p = 0 (point mass at the tip)

damping:
  modal_zeta: 0.02                   # ASSUMED: damping ratio of every flexible mode, AMM and FEM alike (modal damping)

encoder:
  # Section 3.3.2: "The optical encoder is mounted on the shaft of the motor" and "Both optical encoder and
  # harmonic drives are mounted on the motor shaft"; Quanser's sensor configuration: 2 pi / (4 x 1024) rad
  # per count before the gear. So counts per HUB revolution = lines x 4 x N_r (checked when loading).
  lines_per_rev: 1024                # section 3.3.2 (1024 lines x 4 quadrature edges = 4096 counts per motor rev)
  counts_per_rev: 204800             # per hub (load-side) revolution: 4096 x N_r = 4096 x 50 (3.068e-05 rad per count)
  quantization: floor                # counts = floor(theta / (2 pi / counts_per_rev)): a counter with edges at multiples of one count

strain_gauge:
  position_m: 0.0                    # ASSUMED: gauge at the link base (x_g ~ 0); L_b = L - x_g in eq. 3.41
  amplifier_gain: 2000.0             # section 3.3.2 "gain potentiometer has a constant gain of 2000"
  excitation_v: 5.0                  # ASSUMED bridge excitation
  gauge_factor: 2.0                  # ASSUMED (metal foil gauge)
  active_arms: 1                     # ASSUMED quarter bridge: v = G V_exc GF eps / 4
  adc_bits: 14                       # Q8 board ADC (ASSUMED 14 bit)
  adc_range_v: 10.0                  # Q8 board ADC +-10 V
  noise_std_v: 0.002                 # ASSUMED bridge output noise (1 sigma), used only with a noise seed

amplifier:
  current_gain_a_v: 0.5              # Table 3.4
  max_continuous_current_a: 3.0      # Table 3.4
  peak_current_a: 5.0                # Table 3.4
  max_voltage_v: 28.0                # Table 3.4 (voltage compliance)
  peak_power_w: 300.0                # Table 3.4 (not enforced)
  bandwidth_hz: 10000.0              # Table 3.4; current loop K_c = 2 pi f L_a
  current_loop_integral: true        # ASSUMED: PI current loop, zero cancels La/Ra (DC gain exactly 0.5 A/V)
  thermal_time_constant_s: 1.0       # ASSUMED I^2t fold-back time constant (peak -> continuous)
  voltage_gain_v_v: 2.8              # ASSUMED voltage-amplifier option: +-10 V command -> +-28 V

limits:
  low_rad: -1.57                     # ASSUMED limit-switch angles (section 3.3.2 gives no values)
  high_rad: 1.57
