"""Physics of the flexible link (motor, AMM and FEM beam models, amplifier, sensors) and the plant and amplifier nodes."""
