"""What a window costs each classifier to read, side by side: the predictor's forward pass.

    .venv/bin/python bench/model_cost.py [--models stats-mlp,legs] [--width 512] [--window 160]
        [--batches 1,64] [--repeats 50] [--threads 1]

Untrained weights (the cost does not depend on their values), evaluation mode, one torch
thread by default as the predict server runs. Each batch size is timed for every model in
turn, round after round, so a change in the machine's load hits them all; the figure is the
median over rounds, in ms per window.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from morphid.schemas.model_inputs import NUM_INPUTS
from morphid.trainer.models import build_model


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--models", default="stats-mlp,legs")
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--window", type=int, default=160)
    parser.add_argument("--batches", default="1,64")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    mean, std = rng.normal(size=NUM_INPUTS), rng.uniform(0.5, 2.0, NUM_INPUTS)
    models = {name: build_model(name, args.width, args.window, mean, std).eval() for name in args.models.split(",")}
    for name, model in models.items():
        print(f"{name}: {sum(p.numel() for p in model.parameters()):,} parameters")
    for batch in (int(b) for b in args.batches.split(",")):
        x = torch.from_numpy(rng.normal(size=(batch, args.window, NUM_INPUTS)).astype(np.float32))
        times: dict[str, list[float]] = {name: [] for name in models}
        with torch.no_grad():
            for _ in range(args.repeats):
                for name, model in models.items():
                    start = time.perf_counter()
                    model(x)
                    times[name].append((time.perf_counter() - start) * 1e3 / batch)
        reference = statistics.median(times[next(iter(models))])
        for name, ms in times.items():
            median = statistics.median(ms)
            print(f"batch {batch:>4} {name:>16}: {median:.3f} ms/window ({median / reference:.2f}x)")


if __name__ == "__main__":
    main()
