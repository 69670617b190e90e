# Eq. 4.1 gains tuned by the thesis' genetic algorithm (section 4.2.1, p. "The final gains we
# obtained using GA tuning are 17.9569, 3.9904 and 1.2505 for Kp, Kd and Kf").
# Units: kp [V/rad], kd [V s/rad], kf [V s/m]. Use: --ros-args --params-file thesis_ga.yaml
/flexlink/controller:
  ros__parameters:
    kp: 17.9569
    kd: 3.9904
    kf: 1.2505
