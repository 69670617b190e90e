# Eq. 4.1 gains tuned by the thesis' bacterial foraging optimisation (section 4.2.2: "17.3955,
# 1.8010 and 17.6588 for Kp, Kd and Kf"; the thesis text says "using GA tuning" there, a typo).
# Units: kp [V/rad], kd [V s/rad], kf [V s/m]. Use: --ros-args --params-file thesis_bfo.yaml
/flexlink/controller:
  ros__parameters:
    kp: 17.3955
    kd: 1.8010
    kf: 17.6588
