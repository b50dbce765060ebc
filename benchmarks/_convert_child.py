"""Shared by the conversion benchmarks: time one conversion in this (child) process.

The benchmarks run the conversion in a fresh child process so that its peak memory is the
converter's alone; this module is what that child runs.
"""
from __future__ import annotations

import json
import resource
import time
from pathlib import Path
from typing import Any, Callable


def peak_rss_mb() -> float:
    """This process's peak RSS (VmHWM: reset at exec, so the parent's size does not count), MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return float(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def timed_convert(convert: Callable[[Any], Any], check: bool) -> dict[str, Any]:
    """Run ``convert(validate)`` (validate = the replay check, timed apart, or None) and return
    total and check seconds, counts, fidelity figures and peak RSS; also printed as JSON."""
    from sil_sumo.core.schema import ScenarioMeta  # noqa: PLC0415
    from sil_sumo.sim.replay import check_replay  # noqa: PLC0415

    timing = {"check_s": 0.0}

    def validate(files: Any) -> dict:
        t = time.perf_counter()
        fig = check_replay(files.root)
        timing["check_s"] = time.perf_counter() - t
        return fig

    t0 = time.perf_counter()
    files = convert(validate if check else None)
    total = time.perf_counter() - t0
    meta = ScenarioMeta.read(files)
    out = {"total_s": total, "check_s": timing["check_s"], "rows": meta.counts["rows"],
           "vehicles": meta.counts["vehicles"], "dropped": meta.vehicles_dropped,
           "fidelity": meta.replay_fidelity, "peak_rss_mb": peak_rss_mb()}
    print(json.dumps(out))
    return out
