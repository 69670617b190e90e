"""Plant.step throughput: one plant vs a batch of 50 stepped together, measured side by side.

Prints JSON. Rounds alternate between the two cases (median of the rounds) so machine load
affects both alike. Also the cost of one closed-loop tick of ``simulate_episode`` (sense,
controller, amplifier, step; the batch tuner's recorded fields) for ``--episode-batches``.
Run: ``python bench/plant.py [--preset link2] [--model amm] [--steps N]``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time

import numpy as np
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams, load_preset
from flexlink_sim.plant import Plant


def _rate(plant: Plant, steps: int) -> float:
    x = plant.initial_state(0.0)
    drive = np.full(plant.batch, 0.2)
    neg = -drive
    t0 = time.perf_counter()
    for k in range(steps):
        x = plant.step(x, drive if (k // 200) % 2 == 0 else neg)
    return steps / (time.perf_counter() - t0)


def _per_call_us(fn, x, calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn(x)
    return 1e6 * (time.perf_counter() - t0) / calls


def _episode_us_per_tick(params: PlantParams, config: ModelConfig, batch: int, ticks: int) -> float:
    from flexlink_control.episode import SCORING_FIELDS, simulate_episode  # noqa: PLC0415
    from flexlink_control.tip_feedback import (  # noqa: PLC0415
        TipFeedbackController,
        TipFeedbackGains,
    )
    from flexlink_sim.amplifier import Amplifier  # noqa: PLC0415

    plant = Plant(params, config, batch=batch)
    ctrl = TipFeedbackController(TipFeedbackGains(17.9569, 3.9904, 1.2505), batch=batch)
    if config.drive == "torque":  # no amplifier in the loop
        return float("nan")
    amp = Amplifier(params.amplifier, mode=config.drive, batch=batch)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        simulate_episode(plant, ctrl, amp, 0.5, ticks * plant.dt_s, fields=SCORING_FIELDS)
        best = min(best, (time.perf_counter() - t0) / ticks)
    return 1e6 * best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--preset", default="link2")
    parser.add_argument("--model", choices=["amm", "fem"], default="amm")
    parser.add_argument("--drive", choices=["torque", "voltage", "current"], default="current")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--batch", type=int, default=50)
    parser.add_argument("--episode-batches", default="1,50,1000")
    parser.add_argument("--episode-ticks", type=int, default=2000)
    args = parser.parse_args()
    params = load_preset(args.preset)
    config = ModelConfig(model=args.model, drive=args.drive)
    single = Plant(params, config, batch=1)
    batch = Plant(params, config, batch=args.batch)
    _rate(single, 1000)
    _rate(batch, 1000)
    r1, rb = [], []
    for _ in range(args.rounds):
        r1.append(_rate(single, args.steps))
        rb.append(_rate(batch, args.steps))
    s1, sb = statistics.median(r1), statistics.median(rb)
    x1 = single.initial_state(0.1)
    sense_us = _per_call_us(single.sense, x1, args.steps // 4)
    truth_us = _per_call_us(single.truth, x1, args.steps // 4)
    episode = {
        b: round(_episode_us_per_tick(params, config, int(b), args.episode_ticks), 2)
        for b in args.episode_batches.split(",")
    }
    print(
        json.dumps(
            {
                "bench": "plant.step",
                "preset": args.preset,
                "model": args.model,
                "drive": args.drive,
                "n_states": single.n_states,
                "batch": args.batch,
                "single_steps_per_s": round(s1),
                "single_us_per_step": round(1e6 / s1, 3),
                "batch_steps_per_s": round(sb),
                "batch_us_per_step": round(1e6 / sb, 3),
                "batch_plant_steps_per_s": round(sb * args.batch),
                "throughput_ratio_batch_vs_single": round(sb * args.batch / s1, 2),
                "single_sense_us": round(sense_us, 3),
                "single_truth_us": round(truth_us, 3),
                "episode_us_per_tick_by_batch": episode,
                "episode_ticks": args.episode_ticks,
                "rounds": args.rounds,
                "steps_per_round": args.steps,
                "python": platform.python_version(),
                "numpy": np.__version__,
            }
        )
    )


if __name__ == "__main__":
    main()
