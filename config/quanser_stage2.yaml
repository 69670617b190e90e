# flexlink preset: stage 2 (the thin link) of the Quanser 2-DOF serial flexible link robot AS BUILT.
# Sources: Quanser's configuration of the rig, config_2dslf.m (quoted in issue 16; "Q:" below), and the
# thesis "Real-Time Tip Position Control of a Flexible Link Robot" (2011), chapter 3 ("thesis" below)
# where Quanser's file is silent. Where the two disagree this preset follows the rig (docs/model.md,
# "Thesis presets and rig presets"). SI units in every key name. "ASSUMED" marks values neither gives.
# This is the default preset of the project (make run, config/graph.yaml, config/tuning.yaml).
name: quanser_stage2
description: Quanser 2DSFL stage 2 as built, 1.5 in x 0.035 in spring steel, maxon 118752 (20 W), harmonic drive 50:1.

link:
  length_m: 0.20185            # Q: L2 = 0.20185 "distance from tip load to base strain gauge" (thesis Table 3.1: 22 cm)
  width_m: 0.0381              # Q: X2 = 1.5 in
  thickness_m: 0.000889        # Q: T2 = 0.035 in (thesis Table 3.1: 0.127 cm, stage 1's thickness)
  density_kg_m3: 7850.0        # ASSUMED: 1095 spring steel (thesis 3.3.1), density given by neither
  youngs_modulus_pa: 2.068427e+11 # Q: Me = 30e6 psi (thesis Table 3.3: 2.0684e11)
  # derived: rho_A = 0.265887 kg/m, EI = 0.461412 N m^2, 3EI/L = E X T^3/(4L) = 6.858 N m/rad (Q: Ks2_th "= 6.9")
  root_compliance_rad_nm: 0.0  # the stiffness follows from the geometry, as in Q (Ks2 = Ks2_th). Q's disputed old
                               # torque-impulse value 2.5 N m/rad (commented out in Q; thesis Table 3.3) is
                               # root_compliance_rad_nm: 0.254180 (flexlink_sim.params.root_compliance_for_stiffness)

motor:
  armature_resistance_ohm: 2.32      # thesis Table 3.2 (maxon 118752; Q does not give it)
  armature_inductance_h: 0.24e-3     # thesis Table 3.2
  torque_constant_nm_a: 0.0232       # Q: Kt2 = Km2 = 0.0232 (thesis Table 3.2: 0.0234)
  back_emf_constant_v_s_rad: 0.0232  # Q: Km2 = 0.0232 V s/rad
  gear_ratio: 50.0                   # Q: Kg2 = 50 (thesis Table 3.3)
  gear_efficiency: 0.75              # Q: Ktg2 = 0.75 Kt2 Kg2 (harmonic-drive torque efficiency)
  rotor_inertia_kg_m2: 1.03e-6       # Q: Jm2 (thesis Table 3.3)
  max_continuous_current_a: 1.21     # thesis Table 3.3 (motor rating; not enforced by the model)
  mechanical_time_constant_s: 0.004  # thesis Table 3.3 (not used by the models)

hub:
  bracket_inertia_kg_m2: 4.4455e-4   # Q: J2fix "motor fixture assembly, from CAD model"; J_h = this + N_r^2 J_m = 3.0196e-3
  viscous_friction_nm_s_rad: 1.5     # Q: B21 "equivalent viscous damping at the drive #2 output shaft, adjusted from
                                     # open-loop step response": a fit of Q's lumped two-inertia model, taken as our
                                     # drive-output friction (it lumps the drive's losses; the identification issue refits it)
  coulomb_friction_nm: 0.0           # ASSUMED: not given (B21 already lumps the drive's losses); the identification issue fits it
  torsional_stiffness_nm_rad: 2.5    # Q: Ks2_exp (commented out, "old" torque-impulse test) = thesis Table 3.3. Disputed,
                                     # not used (see link.root_compliance_rad_nm)

payload:
  # Q: J22 = M22 (a22^2 + b22^2)/12 + M22 L22^2 with M22 = 0.157 kg, a22 = 44.5 mm, b22 = 22.4 mm, L22 = 0.202 m:
  # the end effector ALONE about the hub (a tip mass plus its own small inertia), exactly the thesis' Table 3.3
  # "compounded end effector" 0.0064387 kg m^2.
  compound_inertia_reading: end_effector
  compound_inertia_kg_m2: 0.0064387
  tip_mass_kg: 0.157                 # Q: M22
  # J_p = J22 - M22 L^2 = 4.1984e-5: M22 (a^2 + b^2)/12 = 3.2475e-5 plus the 0.15 mm between L2 and L22
  # (the tip mass sits at the model's tip L = L2, so the total J22 about the hub is kept exactly)
  tip_inertia_kg_m2: 4.19836e-5

damping:
  modal_zeta: 0.02                   # ASSUMED: structural damping of the spring-steel link, every flexible mode. Q's B22 =
                                     # 0.085608 N m s/rad (impulse test) is the damper of its lumped spring: B22/(2 sqrt(Ks2 J22))
                                     # = 0.20 for that one mode; not a property of our beam's modes (identification calibrates it)

encoder:
  lines_per_rev: 1024                # thesis 3.3.2; Q's sensor configuration: 2 pi / (4 x 1024) rad per count before the gear
  counts_per_rev: 204800             # per hub revolution: the encoder is on the motor shaft (thesis 3.3.2), 4096 x N_r = 4096 x 50
  quantization: floor                # counts = floor(theta / (2 pi / counts_per_rev))

strain_gauge:
  position_m: 0.0                    # Q: L2 is measured from the base strain gauge: x_g = 0
  amplifier_gain: 2000.0             # thesis 3.3.2 "gain potentiometer has a constant gain of 2000"
  excitation_v: 8.0972               # ASSUMED, chosen so that G V_exc GF / 4 = 1 / (1.235e-4 strain/V), Q's strain-gauge
                                     # calibration; Q's deflection angle = (2/3)(L/T) x strain is eq. 3.41
  gauge_factor: 2.0                  # ASSUMED (metal foil gauge)
  active_arms: 1                     # ASSUMED quarter bridge
  adc_bits: 14                       # Q8 board ADC (ASSUMED 14 bit)
  adc_range_v: 10.0                  # Q8 board ADC +-10 V
  noise_std_v: 0.002                 # ASSUMED bridge output noise (1 sigma), used only with a noise seed

amplifier:
  current_gain_a_v: 0.5              # thesis Table 3.4
  max_continuous_current_a: 3.0      # thesis Table 3.4
  peak_current_a: 5.0                # thesis Table 3.4
  max_voltage_v: 28.0                # Q: V_MAX = 28 (AMPAQ); thesis Table 3.4
  peak_power_w: 300.0                # thesis Table 3.4 (not enforced)
  bandwidth_hz: 10000.0              # thesis Table 3.4
  current_loop_integral: true        # ASSUMED: PI current loop (DC gain exactly 0.5 A/V)
  thermal_time_constant_s: 1.0       # ASSUMED I^2t fold-back time constant
  voltage_gain_v_v: 2.8              # ASSUMED voltage-amplifier option

limits:
  low_rad: -1.57                     # ASSUMED limit-switch angles (neither source gives them)
  high_rad: 1.57
