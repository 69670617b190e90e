"""Gain tuning by GA and BFO (thesis 4.2).

Fitness eq. 4.2, step metrics, GA and BFO, batch and graph backends, the tuner node.
"""
