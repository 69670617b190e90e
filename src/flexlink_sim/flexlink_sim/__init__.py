"""Physics of the flexible link and the plant and amplifier nodes.

Motor with harmonic drive, AMM and FEM beam models, amplifier and sensors (thesis chapter 3), as
a pure numpy/scipy library; the ``*_node.py`` modules are the thin rclpy layer on top.
"""
