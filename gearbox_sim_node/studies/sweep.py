"""Offline parameter sweeps, without a running ROS graph, written in the node's MCAP layout.

A sweep steps one parameter — the pinion speed, the half backlash b0, the mesh-stiffness coefficient s or the
bearing-stiffness coefficient r (all bearing stiffnesses, radial only, axial only) — and at each step settles
``settle_periods`` mesh periods and records until exactly ``record_periods`` Poincare strobes have fallen, as
the node's sweep command does. The steps are cut into contiguous blocks, balanced by simulated time; inside a
block each step continues from the state the previous one left (a quasi-static sweep), and each block starts
from the static equilibrium of its first step (a ``restart`` marker). The blocks run in parallel on the local
cores (processes), or on a Dask distributed cluster; the partition does not depend on where they run, so the
results are identical.

The file has the node's topics, markers and metadata; it holds the record window of every step (batched
signals, Poincare strobes, decimated topics) and the markers, not the settling. Times in the file run on as if
the blocks had run one after the other.
"""

from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import signals as sg
from ..analysis.sweep_analysis import CLASS_CHANNELS, StepPoints, orbit_scale
from ..limits import MAX_HELD_BYTES, MAX_HELD_SAMPLES, MAX_SETTLE_PERIODS
from ..model.config import ConfigError, apply_overrides, validate
from ..solver.programs import MAX_SWEEP_STEPS, samples_for_periods, samples_for_strobes
from ..solver.stream import Chunk, SimulationDiverged, make_simulator

# sweepable parameter -> (config keys it sets, factor from the value's unit to SI, unit, meaning)
SWEEP_PARAMETERS = {
    "speed_rpm": ((), 1.0, "r/min", "pinion speed"),
    "backlash_um": (("mesh.half_backlash",), 1e-6, "um", "half tooth backlash b0"),
    "mesh_stiffness_scale": (("mesh.stiffness_scale",), 1.0, "", "mesh stiffness coefficient s"),
    "bearing_stiffness_scale": (("bearings.radial_stiffness_scale", "bearings.axial_stiffness_scale"), 1.0, "",
                                "bearing stiffness coefficient r, radial and axial"),
    "bearing_radial_stiffness_scale": (("bearings.radial_stiffness_scale",), 1.0, "",
                                       "bearing stiffness coefficient r, radial only"),
    "bearing_axial_stiffness_scale": (("bearings.axial_stiffness_scale",), 1.0, "",
                                      "bearing stiffness coefficient r, axial only"),
    "input_torque": (("load.input_torque",), 1.0, "N m", "input torque on the pinion"),
    "mesh_damping_ratio": (("mesh.damping_ratio",), 1.0, "", "mesh damping ratio xi"),
    "rayleigh_damping_ratio": (("shafts.rayleigh_damping_ratio",), 1.0, "",
                               "Rayleigh damping ratio of the shafts at their first two flexible modes"),
    "te_amplitude_um": (("mesh.te_amplitude",), 1e-6, "um", "transmission error amplitude e_m"),
    "bearing_damping": (("bearings.damping",), 1.0, "N s/m", "bearing damping on x, y, z"),
    "bearing_clearance_um": (("bearings.radial_clearance", "bearings.axial_clearance"), 1e-6, "um",
                             "bearing clearance b1 = b2"),
    "mesh_stiffness_amplitude": (("mesh.stiffness_amplitude",), 1.0, "N/m", "mesh stiffness amplitude (max - min)/2"),
    "te_phase_deg": (("mesh.te_phase",), math.pi / 180.0, "deg", "transmission error phase phi_1"),
}
MAX_CHUNK_SAMPLES = 20000


@dataclass(frozen=True)
class SweepSpec:
    parameter: str
    values: tuple[float, ...]  # in the parameter's unit
    speed_rpm: float  # the speed of a non-speed sweep
    settle_periods: int
    record_periods: int

    def overrides(self, value: float) -> dict:
        keys, factor, _, _ = SWEEP_PARAMETERS[self.parameter]
        return {k: value * factor for k in keys}

    def speed_of(self, value: float) -> float:
        return value if self.parameter == "speed_rpm" else self.speed_rpm

    def as_dict(self) -> dict:
        return {"program": "sweep", "parameter": self.parameter, "unit": SWEEP_PARAMETERS[self.parameter][2],
                "values": list(self.values), "speed_rpm": self.speed_rpm, "settle_periods": self.settle_periods,
                "record_periods": self.record_periods, "steps": len(self.values)}


def make_spec(cfg: dict, parameter: str, values, speed_rpm: float | None, settle_periods: int,
              record_periods: int) -> SweepSpec:
    """A checked sweep: every value must give a valid config (ConfigError names the value and the range)."""
    if parameter not in SWEEP_PARAMETERS:
        raise ConfigError(f"sweep parameter: got {parameter!r}; accepted: one of {', '.join(SWEEP_PARAMETERS)}")
    values = tuple(float(v) for v in values)
    if not values:
        raise ConfigError("sweep values: none; accepted: at least one value")
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"sweep values: got {values}; accepted: finite numbers")
    speed = float(cfg["load"]["speed_rpm"] if speed_rpm is None else speed_rpm)
    if settle_periods < 0 or record_periods < 1 or int(settle_periods) != settle_periods \
            or int(record_periods) != record_periods:
        raise ConfigError(f"settle/record periods: got {settle_periods}, {record_periods}; accepted: whole "
                          f"numbers >= 0 and >= 1")
    if len(values) > MAX_SWEEP_STEPS:
        raise ConfigError(f"sweep values: {len(values)}; accepted: at most {MAX_SWEEP_STEPS}")
    if settle_periods > MAX_SETTLE_PERIODS:
        raise ConfigError(f"settle periods: got {settle_periods}; accepted: at most {MAX_SETTLE_PERIODS}")
    spec = SweepSpec(parameter, values, speed, int(settle_periods), int(record_periods))
    max_speed = cfg["load"]["max_speed_rpm"]
    for v in values:
        s = spec.speed_of(v)
        if not 0.0 < s <= max_speed:
            raise ConfigError(f"sweep speed: got {s:g} r/min; accepted: (0, {max_speed:g}] r/min")
        validate(apply_overrides(cfg, spec.overrides(v)))  # raises with the key and its range
    # The recorded windows are held until they are written (a block waits for the blocks before it), so the
    # whole sweep's record must fit the memory bound.
    from ..model.gear import GearPairGeometry

    f_mesh = GearPairGeometry.from_config(cfg["gears"]).mesh_frequency_hz
    held = sum(record_periods / f_mesh(spec.speed_of(v)) for v in values) * cfg["solver"]["sample_rate_hz"]
    if held > MAX_HELD_SAMPLES:
        raise ConfigError(f"record periods: {record_periods} per step records {held:.3g} samples in all; accepted: "
                          f"at most {MAX_HELD_SAMPLES} ({MAX_HELD_BYTES // 2**30} GiB of output held at once)")
    return spec


STEPS_PER_BLOCK = 16  # default: a block is a quasi-static sweep of about this many steps
SETTLE_PERIODS = 300  # default mesh periods a step settles before it records (the CLI's too)
RECORD_PERIODS = 100  # default Poincare strobes a step records (the CLI's too)


def blocks_for(n_steps: int, steps_per_block: int = STEPS_PER_BLOCK) -> int:
    """How many blocks a sweep of ``n_steps`` is cut into: a property of the sweep, not of the machine, so that
    the results do not depend on the number of cores or on where the blocks run."""
    return max(1, math.ceil(n_steps / max(1, int(steps_per_block))))


def plan_blocks(cfg: dict, spec: SweepSpec, n_blocks: int) -> list[list[int]]:
    """Contiguous step index blocks of about equal simulated time (the cost of a step)."""
    from ..model.gear import GearPairGeometry

    f_mesh = GearPairGeometry.from_config(cfg["gears"]).mesh_frequency_hz
    cost = np.array([(spec.settle_periods + spec.record_periods) / f_mesh(spec.speed_of(v)) for v in spec.values])
    n_blocks = max(1, min(int(n_blocks), len(cost)))
    mid = (np.cumsum(cost) - 0.5 * cost) / cost.sum()  # where each step's cost is centred, 0..1
    block_of = np.minimum((mid * n_blocks).astype(int), n_blocks - 1)  # non-decreasing: blocks are contiguous
    blocks = [np.nonzero(block_of == b)[0].tolist() for b in range(n_blocks)]
    blocks = [b for b in blocks if b]
    return blocks


@dataclass
class StepResult:
    index: int
    value: float
    speed_rpm: float
    settle_s: float  # simulated duration of the settling, s
    chunk: Chunk | None  # the record window (times from the block's start); None if the step diverged
    record_start_s: float
    record_end_s: float
    diverged: str | None = None  # why the step blew up (its chunk is then None)


@dataclass
class BlockResult:
    indices: list[int]
    steps: list[StepResult] = field(default_factory=list)
    duration_s: float = 0.0  # simulated time of the whole block
    stopped: bool = False  # the stop flag ended the block before its last step (``steps`` has the finished ones)


class StopFlag:
    """Raised once (by a signal handler, or by hand) to stop a sweep where it is; ``is_set`` is all a block reads,
    so a ``multiprocessing.Event`` does the same across processes."""

    def __init__(self) -> None:
        self.raised = False

    def set(self) -> None:
        self.raised = True

    def is_set(self) -> bool:
        return self.raised


class _Stopped(Exception):
    """A block's step cut short by its stop flag (internal: run_block keeps the steps before it)."""


def _advance(sim, n_samples: int, stop) -> None:
    """Run ``n_samples`` (the settling), in bounded chunks whose output is not kept."""
    while n_samples > 0:
        if stop.is_set():
            raise _Stopped
        n = min(n_samples, MAX_CHUNK_SAMPLES)
        sim.settle(n)
        n_samples -= n


def _start_simulator(cfg: dict, spec: SweepSpec, value: float, reuse: dict | None):
    """A simulator at the static equilibrium for the step of ``value``. The blocks of a speed sweep share one
    model, so one that an earlier block of the same sweep left in ``reuse`` is reset rather than rebuilt: its
    state is then that of a new one (same modes, propagators and static equilibrium; tested), without computing
    the modes and propagators again."""
    shared = reuse is not None and spec.parameter == "speed_rpm"
    if shared and "simulator" in reuse:
        sim = reuse["simulator"]
        sim.reset()
        sim.speed_rpm = spec.speed_of(value)
        return sim
    sim = make_simulator(validate(apply_overrides(cfg, spec.overrides(value))), speed_rpm=spec.speed_of(value))
    if shared:
        reuse["simulator"] = sim
    return sim


def run_block(cfg: dict, spec: SweepSpec, indices: list[int], stop=None, reuse: dict | None = None) -> BlockResult:
    """Run the steps ``indices`` in order, each continuing from the previous one (top level: picklable).

    ``stop`` (anything with ``is_set()``) is read between chunks of at most MAX_CHUNK_SAMPLES samples: once it
    is set the block ends there and returns the steps it finished (``stopped`` is then True); the step in
    progress is dropped, never recorded in part. ``reuse``: a dict that the blocks of one sweep run in one
    process share, to start from one simulator (see _start_simulator); None builds one per block."""
    from ..blas import one_blas_thread

    stop = stop if stop is not None else StopFlag()
    with one_blas_thread():
        result = BlockResult(list(indices))
        sim, offset = None, 0.0  # offset: block time already used by earlier simulators (after a blow-up)
        for i in indices:
            if stop.is_set():
                result.stopped = True
                break
            v = spec.values[i]
            if sim is None:  # the block's first step, or the first after a blow-up: from the static equilibrium
                sim = _start_simulator(cfg, spec, v, reuse)
            elif spec.parameter == "speed_rpm":
                sim.speed_rpm = v
            else:
                sim = sim.reconfigured(spec.overrides(v))
            t_settle = offset + sim.time
            try:
                _advance(sim, samples_for_periods(sim, spec.settle_periods), stop)
                t0 = offset + sim.time
                chunks, got = [], 0
                while got < spec.record_periods:
                    if stop.is_set():
                        raise _Stopped
                    c = sim.run(min(MAX_CHUNK_SAMPLES, samples_for_strobes(sim, spec.record_periods - got)))
                    chunks.append(c)
                    got += len(c.strobe_time)
            except SimulationDiverged as exc:
                result.steps.append(StepResult(i, v, spec.speed_of(v), 0.0, None, t_settle, t_settle, str(exc)))
                offset, sim = offset + sim.time, None
                continue
            except _Stopped:
                result.stopped = True
                break
            chunk = Chunk.concatenate(chunks)
            chunk.time += offset
            chunk.strobe_time += offset
            if chunk.sensor_time is not None:
                chunk.sensor_time += offset
            result.steps.append(StepResult(i, v, sim.speed_rpm, t0 - t_settle, chunk, t0, offset + sim.time))
        if result.stopped:  # its time ends with its last finished step: what follows must not overlap the dropped one
            result.duration_s = result.steps[-1].record_end_s if result.steps else 0.0
        else:
            result.duration_s = offset + (sim.time if sim is not None else 0.0)
        return result


def block_step_points(spec: SweepSpec, block: BlockResult) -> list[StepPoints]:
    """The classifier's input for a block's completed steps (diverged steps, which a recording does not hold,
    are left out), taken straight from the simulated record windows."""
    cols = [sg.CHANNEL_INDEX[c] for c in CLASS_CHANNELS]
    out = []
    for st in block.steps:
        if st.chunk is None:
            continue
        c = st.chunk
        points = c.strobe_data[:, cols]
        out.append(StepPoints(st.index, st.value, st.speed_rpm, points,
                              orbit_scale(c.time, c.data[:, cols], st.record_start_s, st.record_end_s, points)))
    return out


def sweep_step_points(cfg: dict, spec: SweepSpec, steps_per_block: int = STEPS_PER_BLOCK,
                      stop=None) -> list[StepPoints]:
    """Run a sweep in this process, block by block as :func:`run_sweep` partitions it, and return what its
    recording's classification would read (no file is written): the same blocks, hence the same numbers."""
    blocks = plan_blocks(cfg, spec, blocks_for(len(spec.values), steps_per_block))
    out: list[StepPoints] = []
    reuse: dict = {}
    for b in blocks:
        result = run_block(cfg, spec, b, stop, reuse)
        if result.stopped:
            raise SweepInterrupted(f"stopped after {len(out) + len(result.steps)} of {len(spec.values)} steps")
        out += block_step_points(spec, result)
    return out


class SweepInterrupted(Exception):
    """An in-process sweep whose stop flag was raised before it finished (its points are not returned)."""


class SweepRecorder:
    """Writes sweep steps in the node's layout (topics, markers, metadata), in the order they are given."""

    def __init__(self, path, cfg: dict, spec: SweepSpec, topics=None, compression: str = "none",
                 settings: dict | None = None, blocks: list[list[int]] | None = None):
        from ..record import messages as rm
        from ..record.layout import open_recording, recording_metadata
        from ..record.topics import load_topics

        self.rm = rm
        self.topics = topics or load_topics()
        rate = cfg["solver"]["sample_rate_hz"]
        program = spec.as_dict() | ({"blocks": [[b[0], b[-1]] for b in blocks]} if blocks else {})
        self.bag = open_recording(path, self.topics, recording_metadata(
            cfg, self.topics, program, settings or {"source": "gearbox-sim sweep"}, rate, 0.0), compression)
        from ..model.gear import GearPairGeometry

        self.builders = rm.make_builders(self.topics.recorded, 1.0 / rate,
                                         GearPairGeometry.from_config(cfg["gears"]).gear_ratio, lambda: cfg)
        self.events_topic = self.topics.one("events").topic
        self.spec = spec
        self.steps_written = 0
        self.diverged_steps = 0

    def marker(self, marker: dict) -> None:
        self.bag.write(self.events_topic, self.rm.marker_message(marker), self.rm.time_ns(marker["time"]))

    def _write(self, items) -> None:
        for topic, t_ns, data in items:
            self.bag.write(topic, data, t_ns)

    def start(self) -> None:
        self.marker({"event": "sweep_start", "time": 0.0, **self.spec.as_dict()})

    def write_block(self, block: BlockResult, offset_s: float) -> None:
        p = self.spec.parameter
        self.marker({"event": "restart", "time": offset_s, "reason": "a block of a parallel sweep starts from the "
                                                                     "static equilibrium"})
        for st in block.steps:
            c = st.chunk
            fields = {"step": st.index, "speed_rpm": st.speed_rpm, p: st.value}
            if c is None:  # blew up: reported, nothing recorded
                self.marker({"event": "diverged", "time": offset_s + st.record_start_s, **fields,
                             "where": "sweep step", "reason": st.diverged})
                self.diverged_steps += 1
                continue
            self.marker({"event": "step_start", "time": offset_s + st.record_start_s - st.settle_s, **fields})
            self.marker({"event": "record_start", "time": offset_s + st.record_start_s, **fields})
            self._write(self.rm.chunk_messages(self.builders, c.time + offset_s, c.data, c.strobe_time + offset_s,
                                               c.strobe_data, None if c.sensor_time is None
                                               else c.sensor_time + offset_s, c.sensor_data))
            self._write(self.rm.flush_messages(self.builders))  # each record window ends its batches
            self.marker({"event": "record_end", "time": offset_s + st.record_end_s, **fields,
                         "strobes": int(len(c.strobe_time))})
            self.steps_written += 1

    def close(self, end_time_s: float, aborted: str | None = None) -> None:
        if aborted:
            self.marker({"event": "aborted", "time": end_time_s, "reason": aborted})
        else:
            self.marker({"event": "sweep_end", "time": end_time_s, "steps": self.steps_written})
        self.bag.close()


class _WorkerStop:
    """A worker's stop flag: the parent's event, or a SIGTERM sent to the worker itself (a process group's
    SIGTERM reaches the workers too). The handler only sets a local flag: a multiprocessing Event's lock is not
    safe to take from a handler that may have interrupted its holder."""

    def __init__(self, event) -> None:
        self.event = event
        self.terminated = False

    def is_set(self) -> bool:
        return self.terminated or self.event.is_set()


_WORKER_STOP: _WorkerStop | None = None  # in a sweep's worker process


def _start_worker(stop_event) -> None:
    """Worker processes leave Ctrl-C to the parent, which tells them to stop through ``stop_event``; they are
    never killed, so they must stop themselves on SIGTERM, at their next chunk."""
    import signal

    global _WORKER_STOP
    _WORKER_STOP = _WorkerStop(stop_event)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda signum, frame: setattr(_WORKER_STOP, "terminated", True))


def _in_worker(work, item):
    return work(item, _WORKER_STOP)


POLL_S = 0.2  # how often the parent looks for a stop request while work runs elsewhere, s


# The three executors of offline work (a sweep's blocks, a calibration's tasks): ``work(item, stop)`` is a
# picklable top-level callable (a functools.partial of one), ``absorb`` takes each result in this process.
def run_in_process(work, items, stop, absorb) -> None:
    """The items one after the other in this process; ``stop`` is passed on (read at every chunk)."""
    for item in items:
        if stop.is_set():
            break
        absorb(work(item, stop))


def run_on_local_pool(work, items, workers: int, stop, absorb) -> None:
    """The items on ``workers`` spawned processes. A stop request reaches the workers through a shared event:
    the running items return what they finished at their next chunk, the queued ones are cancelled."""
    import concurrent.futures as cf
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    stop_event = ctx.Event()  # read by the workers (StopFlag is this process's alone)
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_start_worker,
                                  initargs=(stop_event,))
    try:
        futures = [pool.submit(_in_worker, work, item) for item in items]
        remaining = set(futures)
        while remaining and not stop.is_set():
            finished, remaining = cf.wait(remaining, timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
            for f in sorted(finished, key=futures.index):
                absorb(f.result())
        if remaining:
            stop_event.set()
            pool.shutdown(wait=True, cancel_futures=True)
            for f in sorted(remaining, key=futures.index):
                if not f.cancelled():
                    absorb(f.result())
    finally:
        stop_event.set()  # after a failure the other running items need not run on
        pool.shutdown(wait=True, cancel_futures=True)


def run_on_dask(work, items, scheduler: str, stop, absorb) -> None:
    """The items as tasks on a Dask distributed scheduler. A cluster's running tasks cannot be cut short: on a
    stop request what has not come back is cancelled and dropped."""
    import time as _time

    from distributed import Client

    client = Client(scheduler)
    try:
        futures = [client.submit(work, item, None, pure=False) for item in items]
        remaining = list(futures)
        while remaining and not stop.is_set():
            for f in [f for f in remaining if f.done()]:
                remaining.remove(f)
                absorb(f.result())
            if remaining:
                _time.sleep(POLL_S)
        if remaining:
            client.cancel(remaining)
    finally:
        client.close()


def run_sweep(cfg: dict, spec: SweepSpec, out: str | Path, *, workers: int | None = None,
              dask_scheduler: str | None = None, steps_per_block: int = STEPS_PER_BLOCK,
              progress: bool | None = None, compression: str = "none", stop: StopFlag | None = None,
              on_block=None) -> dict:
    """Run the sweep and write ``out``; returns a summary. ``on_block``, if given, is called with each finished
    :class:`BlockResult` (in the order they finish).

    Each block is written as soon as the blocks before it are (and the file flushed). Ctrl-C or SIGTERM (or
    ``stop`` set by the caller) stops the sweep without losing what is finished: the running blocks stop at
    their next chunk and keep their finished steps, blocks not yet in order are appended, an ``aborted`` marker
    ends the file and ``aborted`` in the summary says how many steps were done.

    The signal handler only raises the stop flag, which the executors read between blocks and every POLL_S; it
    never raises into the middle of a write or of the process pool's own locking, and the worker processes are
    never killed, so a stop leaves neither a worker nor the file half-written."""
    import os
    import signal
    import threading
    import time as _time

    workers = max(1, int(workers or os.cpu_count() or 1))
    blocks = plan_blocks(cfg, spec, blocks_for(len(spec.values), steps_per_block))
    progress = sys.stderr.isatty() if progress is None else progress
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(spec.values), unit="step", desc="sweep")
    rec = SweepRecorder(out, cfg, spec, compression=compression, blocks=blocks)
    rec.start()
    order = [b[0] for b in blocks]
    pending: dict[int, BlockResult] = {}
    state = {"next": 0, "offset": 0.0, "done": 0, "stopped": False}
    stop = stop if stop is not None else StopFlag()

    def write(b: BlockResult) -> None:
        """Append a block at the end of the file's simulated time, which it then moves on."""
        if not b.steps:  # stopped before its first step finished
            return
        rec.write_block(b, state["offset"])
        state["offset"] += b.duration_s

    def absorb(r: BlockResult) -> None:
        if on_block is not None:
            on_block(r)
        pending[r.indices[0]] = r
        state["done"] += len(r.steps)
        state["stopped"] |= r.stopped
        while state["next"] < len(order) and order[state["next"]] in pending:
            write(pending.pop(order[state["next"]]))
            state["next"] += 1
        rec.bag.flush()
        if bar is not None:
            bar.update(len(r.steps))

    def on_signal(signum, frame):
        stop.set()

    t0 = _time.perf_counter()
    error = None
    previous_handlers = {}
    if threading.current_thread() is threading.main_thread():
        previous_handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    work = functools.partial(run_block, cfg, spec)  # work(indices, stop)
    try:
        if dask_scheduler:
            run_on_dask(work, blocks, dask_scheduler, stop, absorb)
        elif workers == 1 or len(blocks) == 1:
            run_in_process(work, blocks, stop, absorb)
        else:
            run_on_local_pool(work, blocks, workers, stop, absorb)
    except BaseException as exc:  # a block that failed (not one that diverged: that is a result)
        error = exc
        raise
    finally:
        if bar is not None:
            bar.close()
        aborted = None
        if error is not None:
            aborted = f"failed: {type(error).__name__}: {error}; {state['done']} of {len(spec.values)} steps done"
        elif (stop.is_set() or state["stopped"]) and state["done"] < len(spec.values):
            aborted = f"interrupted: {state['done']} of {len(spec.values)} steps done"
        for first in sorted(pending):  # finished, but after a block that did not finish
            write(pending.pop(first))
        rec.close(state["offset"], aborted)
        for sig, handler in previous_handlers.items():
            signal.signal(sig, handler)
    wall = _time.perf_counter() - t0
    return {"out": str(out), "parameter": spec.parameter, "steps": len(spec.values),
            "steps_done": rec.steps_written, "steps_diverged": rec.diverged_steps, "blocks": len(blocks),
            "workers": workers,
            "scheduler": dask_scheduler or ("local processes" if workers > 1 and len(blocks) > 1 else "in process"),
            "simulated_s": state["offset"], "wall_s": wall, "aborted": aborted}
