"""Gain tuning by GA and BFO (thesis 4.2): fitness eq. 4.2, batch and graph backends, the tuner node."""
