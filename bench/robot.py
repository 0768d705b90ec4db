"""Robot-family figures: URDF builds per second, filter acceptance, cost per accepted robot.

.venv/bin/python bench/robot.py [--codes 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import tempfile
import time

import numpy as np
from morphid.schemas.morphology import sample_code
from morphid.workers.sampling import filtered_draws
from morphid.workers.sim import PhysicsSession
from morphid.workers.urdf import urdf_xml


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--codes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    codes = [sample_code(rng) for _ in range(args.codes)]
    start = time.perf_counter()
    for code in codes:
        urdf_xml(code)
    builds = len(codes) / (time.perf_counter() - start)

    with tempfile.TemporaryDirectory() as tmp, PhysicsSession(tmp) as session:
        start = time.perf_counter()
        results = [r for (_, r), _ in zip(filtered_draws(session, args.seed), range(args.codes))]
        wall = time.perf_counter() - start
    accepted = [r for r in results if r.accepted]
    reasons = collections.Counter(r.reason for r in results if not r.accepted)
    print(f"URDF builds per second:           {builds:.0f}")
    print(f"filter acceptance over {len(results)} codes: {len(accepted) / len(results):.1%} ({len(accepted)} accepted)")
    print(f"rejections by reason:             {dict(reasons)}")
    print(f"median s per accepted robot:      {np.median([r.seconds for r in accepted]):.3f} (own search time)")
    print(f"wall s per accepted robot:        {wall / max(len(accepted), 1):.3f} (rejected draws included)")
    print(f"mean postures simulated per draw: {np.mean([r.simulated for r in results]):.2f}")


if __name__ == "__main__":
    main()
