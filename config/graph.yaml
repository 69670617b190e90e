# Node parameters of the 1 kHz graph (ROS 2 parameter-file form, values only).
# The schemas (units, ranges, read-only flags) are declared once in the nodes:
#   flexlink_sim.plant_node.PLANT_PARAMS, flexlink_sim.amplifier_node.AMPLIFIER_PARAMS,
#   flexlink_control.controller_node.CONTROLLER_PARAMS; tests/nodes/test_config.py checks that
#   every key here exists there and is in range.
# `flexlink up` and sim.launch.py load this file, then a gains file (config/gains/*.yaml), then
# their own overrides (mode, model, preset, use_sim_time).
/flexlink/**:
  ros__parameters:
    # graph-wide (a ROS wildcard key): every node of the graph that has the parameter takes it
    preset: quanser_stage2     # config/quanser_stage2.yaml: the rig as built (thesis presets: link1, link2; flexlink up --preset); plant or driver, amplifier (current limits), controller (L, limit switches)
    sample_rate_hz: 1000.0     # thesis: 1 kHz (1 ms sample time)
    diagnostics_period_s: 1.0
    drive: current             # motor_drive carries i_ref [A] (linear current amplifier): plant or driver, amplifier
/flexlink/plant:
  ros__parameters:
    model: amm                 # amm | fem
    n_modes: 2                 # thesis: 2 assumed modes
    n_elements: 1              # thesis: 1 finite element
    mode: realtime             # realtime | lockstep (flexlink up --mode)
    continuous: false          # true: the 1 kHz loop runs from start-up, no episodes (realtime)
    noise_seed: 0              # seeded strain-gauge noise; -1 = noise-free sensors
    spin_margin_s: 0.00025
    thread_priority: 50        # SCHED_FIFO of the realtime tick loop (as ros2_control); 0: off
    start_delay_s: 0.005
    drive_timeout_s: 0.05
    setpoint_settle_s: 0.05
    match_timeout_s: 5.0
    lockstep_pipeline: 2
    lockstep_resend_s: 0.02
    lockstep_stall_s: 5.0
    late_threshold_s: 0.0005
/flexlink/amplifier:
  ros__parameters:
    watchdog_timeout_s: 0.01   # issue 4: 10 ms
    command_limit_v: 10.0      # Q8 DAC range +-10 V
    start_enabled: true
/flexlink/controller:
  ros__parameters:
    law: tip_feedback          # tip_feedback (eq. 4.1) | state_feedback (Quanser 2DSFL); a gains file sets it
    continuous: false          # true: hold the hub at start-up, publish theta_d changes on setpoint
    theta_d: 0.0
    derivative_cutoff_hz: 50.0 # ASSUMED: the thesis gives no cut-off for its derivative filters
    output_limit_v: 10.0       # Q8 DAC range +-10 V
