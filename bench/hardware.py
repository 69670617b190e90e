"""Cost of one driver tick on the sim board next to the sim plant's physics (prints JSON).

Both sides do one period's work, side by side in one run: the sim board path is BoardIO.read
(encoder, ADC, limit lines, checks), BoardIO.write_current (DAC), SimBackend.advance (amplifier +
Plant.step + sampling); the graph path is Amplifier.apply + Plant.sense + Plant.truth +
Plant.step, what the amplifier and plant nodes call per tick (the sim board emulates both).
Target: the driver's I/O stays within 2x that physics, so that the driver keeps 1 kHz wherever
the sim graph does.
"""

from __future__ import annotations

import json
import time

import numpy as np
from flexlink_hardware.driver_core import BoardIO, DriverSettings
from flexlink_hardware.sim_backend import SimBackend
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant

N = 5000
params = load_preset("link1")


def driver_tick_s() -> float:
    board = SimBackend(params, 1e-3, noise_seed=0)
    io = BoardIO(board, DriverSettings.from_params(params, 1e-3))
    io.connect()
    io.enable()
    t0 = time.perf_counter()
    for _ in range(N):
        io.read()
        io.write_current(0.01)
        io.advance()
    return (time.perf_counter() - t0) / N


def plant_tick_s() -> float:
    plant = Plant(params, dt_s=1e-3, noise_seed=0)
    amp = Amplifier(params.amplifier, "current", dt_s=1e-3)
    x = plant.initial_state(0.0)
    u = np.array([0.02])
    t0 = time.perf_counter()
    for _ in range(N):
        plant.sense(x)
        plant.truth(x)
        x = plant.step(x, amp.apply(u).drive)
    return (time.perf_counter() - t0) / N


driver_tick_s()
plant_tick_s()  # warm up
d = min(driver_tick_s() for _ in range(3))
p = min(plant_tick_s() for _ in range(3))
print(
    json.dumps(
        {
            "bench": "hardware",
            "driver_sim_board_tick_us": round(d * 1e6, 1),
            "graph_physics_tick_us": round(p * 1e6, 1),
            "ratio_driver_over_plant": round(d / p, 2),
            "target_ratio_max": 2.0,
            "ok": d / p <= 2.0,
        }
    )
)
