# State feedback of Quanser's 2DSFL position control (u = K (r - x) on theta, alpha = y(L)/L and
# their rates), stage-2 design Q = diag(2500, 1, 1, 50), R = 10 on Quanser's lumped model:
# K = [15.81, -40.33, 0.424, -0.711] A/rad, A s/rad. The gains here are K / 0.5 A/V (Table 3.4)
# in V/rad, V s/rad, the units of the controller's command. Filters as Quanser's: alpha low-pass
# 2 Hz, zeta 0.9; hub-rate derivative filter 40 Hz, zeta 0.9. docs/control.md compares it.
# Use: flexlink up --gains config/gains/quanser_2dsfl.yaml ; flexlink analyze --gains ...
/flexlink/controller:
  ros__parameters:
    law: state_feedback
    k_theta: 31.62
    k_alpha: -80.66
    k_theta_dot: 0.848
    k_alpha_dot: -1.422
    alpha_filter_hz: 2.0
    alpha_filter_zeta: 0.9
    rate_filter_hz: 40.0
    rate_filter_zeta: 0.9
