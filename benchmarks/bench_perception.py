"""Microseconds per ``perceive`` call (and per Neighbours build + perceive) for n surrounding vehicles.

Run: ``python benchmarks/bench_perception.py``. Target: well under 20 µs per step at n ~ 20.
Also times ``Perception.features()``, ``collision.overlaps`` and ``neighbours_from_frame``.
"""
from __future__ import annotations

import sys
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sil_sumo.core.perception import Ego, Neighbours, neighbours_from_frame, perceive  # noqa: E402
from sil_sumo.sim.collision import Box, overlaps  # noqa: E402


def scene(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """A random 3-lane scene of n vehicles within ±150 m of the AV."""
    rng = np.random.default_rng(seed)
    rel = rng.integers(-1, 2, n)
    return dict(ds=rng.uniform(-150, 150, n), dy=3.5 * rel + rng.normal(0, 0.3, n), rel=rel,
                v=rng.uniform(20, 40, n), length=rng.choice([4.5, 12.0], n), width=np.full(n, 1.9))


def best_us(fn, number: int) -> float:
    """Best of 5 repeats, µs per call."""
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def main() -> None:
    ego = Ego(30.0, 4.5, 1.9, True, True)
    print(f"{'n':>5} {'perceive':>10} {'build+perceive':>15} {'features':>9} {'overlaps':>9} "
          f"{'from_frame':>11}   (µs per call)")
    for n in (0, 10, 20, 30, 100):
        s = scene(n)
        nb = Neighbours(s["ds"], s["dy"], s["rel"], s["v"], s["length"], s["width"])
        p = perceive(ego, nb)

        def build_and_perceive() -> None:
            perceive(ego, Neighbours(s["ds"], s["dy"], s["rel"], s["v"], s["length"], s["width"]))

        xy = np.stack([1000.0 + s["ds"], s["dy"]], axis=1)
        boxes = Box(xy[:, 0], xy[:, 1], np.full(n, 90.0), s["length"], s["width"])
        ego_box = (1000.0, 0.0, 90.0, 4.5, 1.9)
        lanes = 1 + s["rel"]
        same = np.ones(n, bool)
        head = np.full(n, 90.0)
        number = 20000
        print(f"{n:>5} {best_us(lambda: perceive(ego, nb), number):>10.2f} "
              f"{best_us(build_and_perceive, number):>15.2f} "
              f"{best_us(p.features, number):>9.2f} "
              f"{best_us(lambda: overlaps(ego_box, boxes), number):>9.2f} "
              f"{best_us(lambda: neighbours_from_frame((1000.0, 0.0), 90.0, 1, xy, lanes, same, 3.5, s['v'], s['length'], s['width'], head), number):>11.2f}")


if __name__ == "__main__":
    main()
