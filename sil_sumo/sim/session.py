"""Starting SUMO: libsumo in-process by default, sumo-gui through traci with ``gui=True``.

The options are the ones measured in docs/architecture.md: collisions are only warned about (SUMO's
own teleport action misses moveToXY vehicles) with a zero min-gap factor, no teleports, and a
fixed seed. libsumo runs one simulation per process: a second ``start`` replaces the first, so
batches use one process per worker.

SUMO completes an output file (``--fcd-output`` ...) only when its simulation is closed or
reloaded, so a session writing files is closed by ``close_outputs`` after its episode, and every
open session is closed when the process exits (also in multiprocessing workers): every file
written parses.
"""
from __future__ import annotations

import atexit
import multiprocessing.util
import os
import sys
import warnings
import weakref
from pathlib import Path
from typing import Any, Protocol, Sequence

import libsumo
from sumolib import checkBinary

#: SUMO options every session uses (see docs/architecture.md for why each is needed).
BASE_OPTIONS: tuple[str, ...] = (
    "--collision.action", "warn",
    "--collision.mingap-factor", "0",
    "--time-to-teleport", "-1",
    "--no-step-log", "true",
    "--no-warnings", "true",
    "--duration-log.disable", "true",
)


#: SUMO 1.28's default speed mode and lane-change mode (measured): what a vehicle handed back
#: to SUMO's own models gets (``ReplayEngine.release``, the plug-in's ``release``).
DEFAULT_SPEED_MODE = 31
DEFAULT_LANE_CHANGE_MODE = 1621
#: Speed / lane-change mode 0: no safety checks and no lane changes of SUMO's own, for vehicles
#: the project moves itself (replayed vehicles, the AV).
NO_CHECKS_MODE = 0
#: moveToXY keepRoute=2: place the vehicle exactly at x, y (off its route if need be).
KEEP_ROUTE_FREE = 2
#: moveToXY keepRoute=3: the same exact placement, its lane searched on the vehicle's route only.
#: On a curved carriageway (one edge per direction, lane shapes a vertex every 2 m) the free
#: search scores every lane of both edges along their whole shapes: ~3x the cost of this one,
#: which places a vehicle on its route's edge identically (docs/alks.md, Run time).
KEEP_ROUTE_ON_ROUTE = 3


def sumo_args(sumocfg: str | Path | None, step_length_s: float, seed: int,
              extra: Sequence[str] = ()) -> list[str]:
    """The SUMO command-line arguments (without the binary) for one session.

    ``sumocfg`` None: the inputs (``-n NET --additional-files ...``) come in ``extra``.
    """
    cfg = ["-c", str(sumocfg)] if sumocfg is not None else []
    return [*cfg, "--step-length", repr(float(step_length_s)),
            "--seed", str(int(seed)), *BASE_OPTIONS, *extra]


def import_libsumo() -> SumoConnection:
    """Import libsumo quietly (it warns about pyarrow builds it was not compiled against)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
    return libsumo


class SumoConnection(Protocol):
    """A running SUMO as the project calls it: the libsumo module or a traci ``Connection``.

    Both expose the same TraCI API. The project's calls go through the domains below
    (``conn.vehicle.moveToXY``, ``conn.simulation.getTime`` ...); their methods are SUMO's own
    and untyped here (neither libsumo nor traci ships type stubs).
    """

    vehicle: Any        #: vehicles: add, remove, moveToXY, setSpeed, modes, getters, context subscriptions
    vehicletype: Any    #: vTypes: copy and size/colour setters (one template per size group)
    simulation: Any     #: time, step length, arrived / teleported / collision lists, save/load state
    lane: Any           #: lane speed limits and shapes
    edge: Any           #: edge lists
    route: Any          #: routes added for inserted vehicles

    def start(self, cmd: list[str]) -> Any: ...
    def load(self, args: list[str]) -> Any: ...
    def simulationStep(self, step: float = 0.0) -> Any: ...
    def close(self) -> Any: ...


def sumo_option(conn: Any, name: str, default: str) -> str:
    """The running simulation's option ``name`` (e.g. 'lateral-resolution'), as SUMO prints it;
    ``default`` when it cannot be read (an older SUMO without ``simulation.getOption``)."""
    try:
        return str(conn.simulation.getOption(name))
    except Exception:  # noqa: BLE001 - older SUMO without simulation.getOption
        return default


def traci_errors(conn: SumoConnection) -> tuple[type[BaseException], ...]:
    """The exception classes a TraCI error can arrive as on ``conn``.

    Importing libsumo replaces ``traci.exceptions.TraCIException`` with its own class, while a
    traci connection opened earlier or later still raises traci's original one (measured, SUMO
    1.28), so every variant present is caught.
    """
    found = [getattr(conn, "TraCIException", None)]
    for name in ("traci.connection", "traci.exceptions", "traci.domain", "libsumo"):
        mod = sys.modules.get(name)
        found.append(getattr(mod, "TraCIException", None) if mod else None)
    if not any(found):
        from traci.exceptions import TraCIException  # lazy: traci: only sumo-gui / --traci runs use it

        found.append(TraCIException)
    return tuple(dict.fromkeys(e for e in found if isinstance(e, type)))



def sumo_errors(conn: SumoConnection) -> tuple[type[BaseException], ...]:
    """``traci_errors`` plus traci's ``FatalTraCIError`` (the SUMO process ended or refused the
    simulation): every error SUMO itself can raise on ``conn``."""
    found = list(traci_errors(conn))
    fatal = [getattr(conn, "FatalTraCIError", None)]
    for name in ("libsumo", "libsumo.libsumo", "traci.exceptions"):
        mod = sys.modules.get(name)
        fatal.append(getattr(mod, "FatalTraCIError", None) if mod else None)
    found += [e for e in fatal if isinstance(e, type)]
    return tuple(dict.fromkeys(found))


#: Open sessions of this process (closed at exit, and by ``close_outputs``).
_OPEN: "weakref.WeakSet[Session]" = weakref.WeakSet()


def _writes_files(args: Sequence[str]) -> bool:
    """The SUMO arguments name an output file (``--fcd-output``, ``--tripinfo-output`` ...)."""
    return any(str(a).startswith("--") and str(a).endswith("-output") for a in args)


def close_outputs() -> int:
    """Close every open session that writes output files, so the files are complete; a later
    ``reload`` restarts it. Returns how many were closed."""
    n = 0
    for session in list(_OPEN):
        if session._open and _writes_files(session.args):
            session.close()
            n += 1
    return n


def close_all() -> None:
    """Close every open session (at process exit: SUMO then finishes its output files)."""
    for session in list(_OPEN):
        try:
            session.close()
        except Exception:  # noqa: BLE001 - at exit, close what can be closed
            pass


atexit.register(close_all)
# multiprocessing workers end with os._exit (no atexit); their exit finalizers do run.
multiprocessing.util.Finalize(None, close_all, exitpriority=100)


class Session:
    """One running SUMO simulation; ``conn`` is the libsumo module or a traci connection.

    Both expose the same TraCI API (``conn.vehicle.moveToXY``, ``conn.simulationStep`` ...),
    so everything downstream is written once against ``conn``.
    """

    _label_counter = 0

    def __init__(self, sumocfg: str | Path | None, step_length_s: float, seed: int = 0,
                 gui: bool = False, extra: Sequence[str] = (), inputs: Sequence[str] = ()) -> None:
        self.sumocfg = Path(sumocfg) if sumocfg is not None else None
        #: Input options used instead of (or besides) the .sumocfg, e.g. ``-n net.xml``.
        self.inputs = list(inputs)
        extra = [*self.inputs, *extra]
        self.step_length_s = float(step_length_s)
        self.gui = gui
        self.args = sumo_args(self.sumocfg, step_length_s, seed, extra)
        if gui:
            import traci  # lazy: traci: only sumo-gui / --traci runs use it
            Session._label_counter += 1
            label = f"sil_sumo_{os.getpid()}_{Session._label_counter}"
            # SIL_SUMO_GUI_BINARY=sumo runs the same traci path headless (used by the tests).
            binary = checkBinary(os.environ.get("SIL_SUMO_GUI_BINARY", "sumo-gui"))
            extra_gui = ["--start", "true", "--quit-on-end", "true"] if "gui" in Path(binary).name else []
            traci.start([binary, *self.args, *extra_gui], label=label)
            self.conn: SumoConnection = traci.getConnection(label)
        else:
            self.conn = import_libsumo()
            self.conn.start(["sumo", *self.args])
        self._open = True
        _OPEN.add(self)

    def reload(self, seed: int, extra: Sequence[str] = ()) -> None:
        """Restart the same configuration with another seed (libsumo.load, ~7 ms; a session
        closed by ``close_outputs`` is started again)."""
        self.args = sumo_args(self.sumocfg, self.step_length_s, seed, [*self.inputs, *extra])
        if not self._open and not self.gui:
            self.conn.start(["sumo", *self.args])
            self._open = True
            return
        self.conn.load(self.args)

    @property
    def time_s(self) -> float:
        return float(self.conn.simulation.getTime())

    def close(self) -> None:
        if self._open:
            try:
                self.conn.close()
            finally:
                self._open = False

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
