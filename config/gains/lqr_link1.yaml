# State feedback by LQR (flexlink design lqr --preset link1 --q 2500,1,1,50 --r 100).
# Continuous LQR on flexlink's model (AMM, 1 flexible mode, ideal current loop).
# K [A/rad, A/rad, A s/rad, A s/rad] = [5.0, -10.7795, 0.543, -0.2705]; the gains below are K / 0.5 A/V in V/rad, V s/rad.
# Quanser's stage-2 K on its lumped model: [15.81, -40.33, 0.424, -0.711] (docs/control.md).
/flexlink/controller:
  ros__parameters:
    law: state_feedback
    k_theta: 10.000000000000009
    k_alpha: -21.55904028669087
    k_theta_dot: 1.0859716665587422
    k_alpha_dot: -0.5409323226635263
    alpha_filter_hz: 2.0
    alpha_filter_zeta: 0.9
    rate_filter_hz: 40.0
    rate_filter_zeta: 0.9
