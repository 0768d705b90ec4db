"""A job as a few lines for a person: what it is, how it ended, what it made, how long it took.

`morphid jobs ... --json` prints the whole view instead, for scripts.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any


def job_summary(job: dict[str, Any]) -> str:
    head = f"job {job['id']} ({job['kind']}) {job['state']}"
    elapsed = _elapsed(job)
    if elapsed is not None:
        head += f" after {elapsed}"
    if job["state"] in ("queued", "running"):
        return f"{head}\n  follow it: morphid jobs show {job['id']} --wait"
    if job["state"] != "succeeded":
        return f"{head}" + (f"\n  {job['error']}" if job.get("error") else "")
    return "\n".join([head, *(f"  {line}" for line in _result_lines(job["kind"], job.get("result") or {}))])


def _result_lines(kind: str, result: dict[str, Any]) -> list[str]:
    if kind in ("generate", "rollout"):
        rejected = ", ".join(f"{k} {v}" for k, v in sorted(result["rejected"].items())) or "none"
        return [
            f"dataset {result['dataset_id']}: {result['robots']} robots, {result['trials']} trials, "
            f"{result['bytes'] / 1e6:.1f} MB",
            f"rejected: {rejected}; dropped for falls: {result['dropped_for_falls']}",
        ]
    if kind == "sample":
        return [
            f"{result['robots']} robots stand; rejected: "
            + (", ".join(f"{k} {v}" for k, v in sorted(result["rejected"].items())) or "none")
        ]
    if kind == "train":
        from morphid.trainer.metrics import Metrics
        from morphid.trainer.report import summary_line

        return [
            f"model {result['model']} v{result['version']}: {result['stop_summary']}",
            f"held-out robots (per robot): {summary_line(Metrics.from_dict(result['metrics']))}",
        ]
    if kind == "identify":
        m = result["metrics"]
        return [
            f"identified {result['robots']} robots of {result['dataset_id']}: exact {m['exact_rate']:.3f}, "
            f"Tot-Acc {m['tot_acc']:.3f}, certified {m['certified_rate']:.3f} ({m['wrong_certified']} wrong), "
            f"p50 {m['seconds_p50']:.2f} CPU s",
            f"results in <home>/{result['results']}",
        ]
    return [f"result: {result}"]


def _elapsed(job: dict[str, Any]) -> str | None:
    if not job.get("started_at"):
        return None
    start = datetime.fromisoformat(job["started_at"])
    end = datetime.fromisoformat(job["finished_at"]) if job.get("finished_at") else datetime.now(start.tzinfo)
    seconds = round((end - start).total_seconds())
    return f"{seconds // 60} min {seconds % 60} s" if seconds >= 60 else f"{seconds} s"
