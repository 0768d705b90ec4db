"""Where the CPU of one kept robot goes: posture search, motion probe, trials, waste.

    .venv/bin/python bench/robot_cost.py [--robots 12] [--trials 10] [--steps 10] [--seed 3]

Draws robots from one sampling stream exactly as a rollout shard does (validity filter,
then babbling) in this process, and attributes every physics step and the CPU time of each
stage to one of: the posture search of draws the filter rejected, the settling of the
accepted draw's candidate postures, its motion probe, the recorded trials, the aborted
trials of kept robots, and everything spent on robots dropped for falls. Physics steps
are counted by wrapping SimRobot.step (a measurement hook, not a change to the code).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import time

from morphid.schemas.babbling import BabblingSettings
from morphid.workers import babbling, posture
from morphid.workers.sampling import filtered_draws
from morphid.workers.sim import PhysicsSession, SimRobot

STAGES = (
    "rejected draws",
    "settling (kept)",
    "motion probe (kept)",
    "recorded trials",
    "aborted trials",
    "dropped robots",
)
Cost = collections.Counter  # {"steps": physics steps, "seconds": CPU seconds}


class Meter:
    """Counts physics steps through a wrapped SimRobot.step; `measure` gives the cost of a block."""

    def __init__(self) -> None:
        self.steps = 0

    @contextlib.contextmanager
    def measure(self):
        cost, steps, start = Cost(), self.steps, time.process_time()
        yield cost
        cost.update(steps=self.steps - steps, seconds=time.process_time() - start)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robots", type=int, default=12)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    settings = BabblingSettings(trials=args.trials, steps=args.steps)
    meter, books = Meter(), {stage: Cost() for stage in STAGES}
    probes: list[Cost] = []  # of the current draw
    trials: list[tuple[Cost, bool]] = []  # of the current robot: (cost, recorded)
    step, keeps_standing, babble_trial = SimRobot.step, posture._keeps_standing, babbling.babble_trial

    def counted(self: SimRobot, n: int) -> None:
        meter.steps += n
        step(self, n)

    def probe(*a):
        with meter.measure() as cost:
            out = keeps_standing(*a)
        probes.append(cost)
        return out

    def trial(*a):
        with meter.measure() as cost:
            out = babble_trial(*a)
        trials.append((cost, out is not None))
        return out

    SimRobot.step, posture._keeps_standing, babbling.babble_trial = counted, probe, trial
    kept = dropped = rejected = 0
    start = time.process_time()
    with PhysicsSession() as session:
        draws = filtered_draws(session, args.seed)
        while kept < args.robots:
            probes.clear()
            with meter.measure() as search:
                draw, result = next(draws)
            if not result.accepted:
                books["rejected draws"].update(search)
                rejected += 1
                continue
            trials.clear()
            recording = babbling.babble_robot(
                session.load(result.code),
                result.posture,
                settings,
                args.seed,
                (0, draw),
                code=result.code,
                robot_index=0,
            )
            probed = sum(probes, Cost())
            if recording.dropped:  # everything this robot cost was wasted
                dropped += 1
                books["dropped robots"].update(search + sum((cost for cost, _ in trials), Cost()))
                continue
            kept += 1
            books["motion probe (kept)"].update(probed)
            books["settling (kept)"].update(search - probed)
            for cost, recorded in trials:
                books["recorded trials" if recorded else "aborted trials"].update(cost)
    total = time.process_time() - start
    steps = sum(b["steps"] for b in books.values())
    print(
        f"{kept} kept robots at {args.trials} trials x {args.steps} gait cycles; {rejected} draws rejected, {dropped} robots dropped for falls"
    )
    print(f"{'stage':<22} {'steps/robot':>12} {'CPU s/robot':>12} {'share':>6}")
    for stage, cost in books.items():
        print(
            f"{stage:<22} {cost['steps'] / kept:>12,.0f} {cost['seconds'] / kept:>12.2f} {cost['seconds'] / total:>6.1%}"
        )
    print(
        f"{'total':<22} {steps / kept:>12,.0f} {total / kept:>12.2f}   ({1e6 * total / steps:.0f} us per physics step, all overhead included)"
    )


if __name__ == "__main__":
    main()
