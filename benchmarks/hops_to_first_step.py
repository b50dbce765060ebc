"""Hops from ``cli.main`` to the first SUMO step of a ``run``: the project frames on the stack.

Runs ``python -m sil_sumo run`` (one keep episode on highd_25, in this process: ``--workers 1``)
under ``sys.setprofile`` and, at the first call of a function named ``simulationStep``, counts
the distinct project frames (files under ``sil_sumo/``) on the stack, and lists them, with the
project calls made before it (and how often the run-path functions that were repeated ran).

    SIL_SUMO_NETS=/work/main/sumo_nets python benchmarks/hops_to_first_step.py OUT_DIR
"""
from __future__ import annotations

import sys
import types
from pathlib import Path

from sil_sumo import cli

PACKAGE = str(Path(cli.__file__).resolve().parent)


class _Found(BaseException):
    pass


def _stack(frame: types.FrameType | None) -> list[str]:
    """The project frames from the outermost to ``frame``: ``module.py:function``."""
    out = []
    while frame is not None:
        name = frame.f_code.co_filename
        if name.startswith(PACKAGE):
            out.append(f"{Path(name).relative_to(PACKAGE)}:{frame.f_code.co_name}")
        frame = frame.f_back
    return out[::-1]


def main() -> None:
    out = sys.argv[1] if len(sys.argv) > 1 else "/tmp/hops_run"
    found: list[str] = []
    calls: dict[str, int] = {}

    def profile(frame: types.FrameType, event: str, arg: object) -> None:
        if event == "call" and frame.f_code.co_filename.startswith(PACKAGE):
            key = f"{Path(frame.f_code.co_filename).relative_to(PACKAGE)}:{frame.f_code.co_name}"
            calls[key] = calls.get(key, 0) + 1
        if event == "call" and frame.f_code.co_name == "simulationStep" and not found:
            found.extend(_stack(frame.f_back))
            raise _Found
        if event == "c_call" and getattr(arg, "__name__", "") == "simulationStep" and not found:
            found.extend(_stack(frame))
            raise _Found

    sys.setprofile(profile)
    try:
        cli.main(["run", "--scenario", "highd_25", "--policy", "keep", "--episodes", "1", "--seeds", "0",
                  "--direction", "l2r", "--out", out, "--quiet", "--workers", "1"])
    except (_Found, SystemExit):
        pass
    finally:
        sys.setprofile(None)
    for f in found:
        print(f)
    watched = ("protocol_scenario", "spec_scenario", "make_policy", "check_inputs", "lock", "done")
    for key, n in sorted(calls.items()):
        if key.split(":")[1] in watched:
            print(f"  calls before the first step: {key} x{n}")
    print(f"project calls before the first step: {sum(calls.values())}")
    print(f"hops (project frames from cli.main to the first simulationStep): {len(found)}")


if __name__ == "__main__":
    main()
