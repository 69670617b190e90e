# State feedback by LQR (flexlink design lqr --preset link2 --q 2500,1,1,50 --r 100).
# Continuous LQR on flexlink's model (AMM, 1 flexible mode, ideal current loop).
# K [A/rad, A/rad, A s/rad, A s/rad] = [5.0, -18.9776, 0.3939, -0.4037]; the gains below are K / 0.5 A/V in V/rad, V s/rad.
# Quanser's stage-2 K on its lumped model: [15.81, -40.33, 0.424, -0.711] (docs/control.md).
/flexlink/controller:
  ros__parameters:
    law: state_feedback
    k_theta: 9.999999999999837
    k_alpha: -37.95523695127104
    k_theta_dot: 0.7878380309797115
    k_alpha_dot: -0.8073142046743914
    alpha_filter_hz: 2.0
    alpha_filter_zeta: 0.9
    rate_filter_hz: 40.0
    rate_filter_zeta: 0.9
