# flexlink preset: stage 1 (the wide link, carrying stage 2) of the Quanser 2-DOF serial flexible link
# robot AS BUILT. Sources: Quanser's configuration of the rig, config_2dslf.m (quoted in issue 16; "Q:"
# below), and the thesis (2011), chapter 3 ("thesis") where Quanser's file is silent. Where the two
# disagree this preset follows the rig (docs/model.md). SI units in every key name. "ASSUMED" marks
# values neither gives.
name: quanser_stage1
description: Quanser 2DSFL stage 1 as built, 3.0 in x 0.050 in spring steel, maxon 273759 (90 W), harmonic drive 100:1.

link:
  length_m: 0.202              # Q: L1 = 0.202 "distance from tip load to base strain gauge" (thesis Table 3.1: 22 cm)
  width_m: 0.0762              # Q: X1 = 3.0 in (thesis Table 3.1: 7.62 cm)
  thickness_m: 0.00127         # Q: T1 = 0.050 in (thesis Table 3.1: "2.261 cm", no steel strip)
  density_kg_m3: 7850.0        # ASSUMED: 1095 spring steel (thesis 3.3.1)
  youngs_modulus_pa: 2.068427e+11 # Q: Me = 30e6 psi
  # derived: rho_A = 0.759676 kg/m, EI = 2.690451 N m^2, 3EI/L = E X T^3/(4L) = 39.957 N m/rad (Q: Ks1_th "= 40.0")
  root_compliance_rad_nm: 0.0  # the stiffness follows from the geometry, as in Q (Ks1 = Ks1_th). Q's old impulse-test
                               # value 27 N m/rad (commented out) is root_compliance_rad_nm: 0.012010

motor:
  armature_resistance_ohm: 11.5      # thesis Table 3.2 (maxon 273759)
  armature_inductance_h: 3.16e-3     # thesis Table 3.2
  torque_constant_nm_a: 0.119        # Q: Kt1 = Km1 = 0.119 (thesis Table 3.2)
  back_emf_constant_v_s_rad: 0.119   # Q: Km1
  gear_ratio: 100.0                  # Q: Kg1 = 100
  gear_efficiency: 0.75              # Q: Ktg1 = 0.75 Kt1 Kg1
  rotor_inertia_kg_m2: 6.28e-6       # Q: Jm1
  max_continuous_current_a: 0.944    # thesis Table 3.3 (motor rating; not enforced)
  mechanical_time_constant_s: 0.005  # thesis Table 3.3 (not used)

hub:
  bracket_inertia_kg_m2: 7.3616e-4   # Q: J1fix (CAD); J_h = this + N_r^2 J_m = 0.063536
  viscous_friction_nm_s_rad: 4.0     # Q: B11 "adjusted from open-loop step response" (a lumped-model fit, see quanser_stage2)
  coulomb_friction_nm: 0.0           # ASSUMED: not given
  torsional_stiffness_nm_rad: 27.0   # Q: Ks1_exp (commented out, old torque-impulse test; thesis Table 3.3: 22). Not used

payload:
  # Q: J12 = J12_cad - M12 0.079^2 = 0.17043 kg m^2, "end-effector loaded with the second serial link mechanism",
  # about the stage-1 axis: the end effector (the whole second stage) alone, as for stage 2.
  compound_inertia_reading: end_effector
  compound_inertia_kg_m2: 0.17043
  tip_mass_kg: 1.578                 # Q: M12
  tip_inertia_kg_m2: 0.106041        # J12 - M12 L1^2 (ASSUMED: the second stage's mass centre at the tip, L1)

damping:
  modal_zeta: 0.02                   # ASSUMED (Q: B12 = 0, "neglected")

encoder:
  lines_per_rev: 1024                # thesis 3.3.2; Q: 2 pi / (4 x 1024) rad per count before the gear
  counts_per_rev: 409600             # per hub revolution: encoder on the motor shaft, 4096 x N_r = 4096 x 100
  quantization: floor

strain_gauge:
  position_m: 0.0                    # Q: L1 is measured from the base strain gauge
  amplifier_gain: 2000.0             # thesis 3.3.2
  excitation_v: 8.0972               # ASSUMED: G V_exc GF / 4 = 1 / 1.235e-4 V per strain (Q's calibration, as stage 2)
  gauge_factor: 2.0                  # ASSUMED
  active_arms: 1                     # ASSUMED quarter bridge
  adc_bits: 14                       # Q8 board ADC (ASSUMED 14 bit)
  adc_range_v: 10.0                  # Q8 board ADC +-10 V
  noise_std_v: 0.002                 # ASSUMED

amplifier:
  current_gain_a_v: 0.5              # thesis Table 3.4
  max_continuous_current_a: 3.0      # thesis Table 3.4
  peak_current_a: 5.0                # thesis Table 3.4
  max_voltage_v: 28.0                # Q: V_MAX = 28
  peak_power_w: 300.0                # thesis Table 3.4 (not enforced)
  bandwidth_hz: 10000.0              # thesis Table 3.4
  current_loop_integral: true        # ASSUMED
  thermal_time_constant_s: 1.0       # ASSUMED
  voltage_gain_v_v: 2.8              # ASSUMED

limits:
  low_rad: -1.57                     # ASSUMED
  high_rad: 1.57
