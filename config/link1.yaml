# flexlink preset: link 1 of the Quanser 2-DOF serial flexible link robot (the thick link).
# Thesis: "Real-Time Tip Position Control of a Flexible Link Robot" (2011), chapter 3.
# SI units in every key name. "ASSUMED" marks values the thesis does not give (see docs/model.md).
name: link1
description: Link 1, 2.261 mm spring-steel link on a maxon 273759 (90 W) motor, harmonic drive 100:1.

link:
  length_m: 0.22               # Table 3.1 (22 cm)
  width_m: 0.0762              # Table 3.1 (7.62 cm)
  thickness_m: 0.002261        # ASSUMED: Table 3.1 says 2.261 cm, a typo for 2.261 mm (a 2.26 cm steel bar is not a flexible link)
  density_kg_m3: 7850.0        # ASSUMED: 1095 spring steel (section 3.3.1), density not given
  youngs_modulus_pa: 2.0684e+11 # Table 3.3
  root_compliance_rad_nm: 0.0  # rigid clamp: the stiffness follows from the geometry, 3EI/L (calibration parameter, docs/model.md)
  # derived (not stored): rho_A = 1.35246 kg/m, I = 7.340e-11 m^4, EI = 15.181 N m^2

motor:
  armature_resistance_ohm: 11.5      # Table 3.2
  armature_inductance_h: 3.16e-3     # Table 3.2 (3.16 mH; La/Ra = 0.27 ms)
  torque_constant_nm_a: 0.119        # Table 3.2
  back_emf_constant_v_s_rad: 0.119   # Table 3.2
  gear_ratio: 100.0                  # Table 3.3
  gear_efficiency: 1.0               # ASSUMED: eq. 3.6 has no drive loss (the rig presets take Quanser's 0.75)
  rotor_inertia_kg_m2: 6.28e-6       # Table 3.3 "moment of inertia at motor shaft"
  max_continuous_current_a: 0.944    # Table 3.3 (motor rating; not enforced by the model)
  mechanical_time_constant_s: 0.005  # Table 3.3 (5 ms; not used by the beam models)

hub:
  bracket_inertia_kg_m2: 7.361e-4    # Table 3.3 "drive mounting bracket"; J_h = this + N_r^2 J_m (eq. 3.5) = 0.063536
  viscous_friction_nm_s_rad: 0.0     # ASSUMED: not given, default 0
  coulomb_friction_nm: 0.0           # ASSUMED: not given, default 0
  torsional_stiffness_nm_rad: 22.0   # Table 3.3; not used by the beam models (3EI/L = 207 N m/rad, docs/model.md)

payload:
  # Table 3.3 "moment of inertia of compounded end effector system", interpreted (ASSUMED) as the
  # inertia of link plus end effector about the hub axis: J_ee = rho_A L^3/3 + m_p L^2 + J_p.
  # For link 1 the "end effector" is the whole second axis (motor, drive, link 2), hence 3.4 kg.
  compound_inertia_reading: link_and_end_effector  # kept so the thesis results stay reproducible; Quanser's J22/J12 is the end effector alone (rig presets)
  compound_inertia_kg_m2: 0.17043
  # derived: m_p = (J_ee - rho_A L^3 / 3) / L^2 = (0.17043 - 0.0048003) / 0.0484 = 3.42210 kg
  tip_mass_kg: 3.42210
  tip_inertia_kg_m2: 0.0             # ASSUMED: J_p = 0 (point mass at the tip)

damping:
  modal_zeta: 0.02                   # ASSUMED: damping ratio of every flexible mode, AMM and FEM alike (modal damping)

encoder:
  # Section 3.3.2: "The optical encoder is mounted on the shaft of the motor" and "Both optical encoder and
  # harmonic drives are mounted on the motor shaft"; Quanser's sensor configuration: 2 pi / (4 x 1024) rad
  # per count before the gear. So counts per HUB revolution = lines x 4 x N_r (checked when loading).
  lines_per_rev: 1024                # section 3.3.2 (1024 lines x 4 quadrature edges = 4096 counts per motor rev)
  counts_per_rev: 409600             # per hub (load-side) revolution: 4096 x N_r = 4096 x 100 (1.534e-05 rad per count)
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
