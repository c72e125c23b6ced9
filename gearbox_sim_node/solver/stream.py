"""Chunked simulation: the object a node, a sweep or a script drives, one chunk at a time.

``Simulator`` keeps the modal state between calls; each :meth:`Simulator.run` returns a :class:`Chunk` with the
output channels of ``signals.CHANNELS`` at the output sample rate and the exact Poincare strobe rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import signals as sg
from ..blas import one_blas_thread
from ..model.assembly import GearboxModel
from ..model.config import ConfigError
from ..model.faults import any_fault, pack_fault_parameters
from ..model.mesh import dead_zone
from ..numerics import aligned_zeros
from . import kernel
from .forces import N_PROJ, P_COS_PHI0, P_SIN_PHI0, PROJECTION_LABELS, Y_A, Y_B, Y_BEARING, Y_C, ForceLaw
from .modal import ModalBasis
from .sensors import sensor_chain


def _live_config(config: dict, overrides, fixed_keys) -> dict:
    """The validated config with ``overrides`` applied, refusing changes to ``fixed_keys`` (ConfigError)."""
    from ..model.config import apply_overrides, flatten, validate

    cfg = validate(apply_overrides(config, overrides))
    before, after = flatten(config), flatten(cfg)
    fixed = [k for k in fixed_keys if before[k] != after[k]]
    if fixed:
        raise ConfigError(f"{', '.join(fixed)}: cannot change while running; accepted: the current value")
    return cfg


class SimulationDiverged(RuntimeError):
    """A numerical blow-up: the state became non-finite or left the sane bound."""

    def __init__(self, time: float, where: str, reason: str):
        self.time, self.where, self.reason = time, where, reason
        super().__init__(f"simulation diverged at t = {time:.6f} s: {where} {reason}")

    def __reduce__(self):  # so that it crosses process boundaries (parallel sweeps)
        return (SimulationDiverged, (self.time, self.where, self.reason))


@dataclass
class Chunk:
    time: np.ndarray  # (n,) s, sample times
    data: np.ndarray  # (n, N_CHANNELS), columns in signals.CHANNELS order
    strobe_time: np.ndarray  # (m,) s, instants of mesh phase = 2 pi k
    strobe_data: np.ndarray  # (m, N_CHANNELS)
    # The sensor channels at the DAQ rate (sensors.enabled; None otherwise): their own clock, contiguous across
    # chunks, a few steps behind the chunk's end (solver/sensors.py).
    sensor_time: np.ndarray | None = None  # (d,) s, DAQ sample times n / daq_rate_hz
    sensor_data: np.ndarray | None = None  # (d, N_SENSOR_CHANNELS), columns in signals.SENSOR_CHANNELS order

    def channel(self, name: str) -> np.ndarray:
        return self.data[:, sg.CHANNEL_INDEX[name]]

    def strobe(self, name: str) -> np.ndarray:
        return self.strobe_data[:, sg.CHANNEL_INDEX[name]]

    def sensor(self, name: str) -> np.ndarray:
        return self.sensor_data[:, sg.SENSOR_CHANNEL_INDEX[name]]

    @staticmethod
    def concatenate(chunks: list["Chunk"]) -> "Chunk":
        sensors = all(c.sensor_time is not None for c in chunks)
        return Chunk(np.concatenate([c.time for c in chunks]), np.concatenate([c.data for c in chunks]),
                     np.concatenate([c.strobe_time for c in chunks]), np.concatenate([c.strobe_data for c in chunks]),
                     np.concatenate([c.sensor_time for c in chunks]) if sensors else None,
                     np.concatenate([c.sensor_data for c in chunks]) if sensors else None)


# The force rows whose truncated modes' static response joins the basis: the mesh's three and the bearings'
# radial ones. The axial rows are left out: with them the Poincare points moved by under 1e-5 of the DTE's
# peak-to-peak at 1000 and 8000 r/min, at four more modes (docs/solver.md).
STATIC_CORRECTION_ROWS = [Y_A, Y_B, Y_C] + [Y_BEARING + 3 * b + axis for b in range(4) for axis in (0, 1)]


class Simulator:
    """Fast FE simulation of a :class:`GearboxModel` (or a config dict) by modal reduction."""

    def __init__(self, model: GearboxModel | dict, speed_rpm: float | None = None, cutoff_hz: float | None = None,
                 sample_rate_hz: float | None = None, substeps: int | None = None, implicit_contacts: str | None = None,
                 contact_events: bool = True, static_correction: bool | None = None):
        """speed_rpm, cutoff_hz, sample_rate_hz, substeps, static_correction and implicit_contacts default to the
        config's ``load`` and ``solver`` values. ``implicit_contacts``: "mesh" treats a separated mesh's cancelled
        spring implicitly, "all" the bearings' inside their clearance too (``solver.implicit_bearings``), "none"
        keeps every nonlinear remainder explicit (for comparison); ``contact_events=False`` leaves the steps in
        which a contact begins or ends uncorrected (for comparison)."""
        with one_blas_thread():
            self._build(model, speed_rpm, cutoff_hz, sample_rate_hz, substeps, implicit_contacts, contact_events,
                        static_correction)

    IMPLICIT_MODES = {"none": kernel.IMPLICIT_NONE, "mesh": kernel.IMPLICIT_MESH, "all": kernel.IMPLICIT_ALL}

    def _build(self, model, speed_rpm, cutoff_hz, sample_rate_hz, substeps, implicit_contacts, contact_events,
               static_correction):
        self.model = model if isinstance(model, GearboxModel) else GearboxModel(model)
        solver = self.model.config["solver"]
        if implicit_contacts is None:
            implicit_contacts = "all" if solver["implicit_bearings"] else "mesh"
        if implicit_contacts not in self.IMPLICIT_MODES:
            raise ValueError(f"implicit_contacts: got {implicit_contacts!r}; accepted: "
                             f"{', '.join(map(repr, self.IMPLICIT_MODES))}")
        self.implicit_contacts = implicit_contacts
        self.contact_events = bool(contact_events)
        self.sample_rate_hz = float(sample_rate_hz or solver["sample_rate_hz"])
        self.substeps = int(substeps or solver["substeps"])
        self.cutoff_hz = float(cutoff_hz or solver["modal_cutoff_hz"])
        self.max_speed_rpm = self.model.config["load"]["max_speed_rpm"]
        self.max_displacement = solver["max_displacement"]
        self.bound = np.full(N_PROJ, self.max_displacement)
        self.law = ForceLaw(self.model)
        self.fault_parameters = pack_fault_parameters(self.model.config, self.model.geometry)
        self.faulty = any_fault(self.model.config["faults"])
        self.static_correction = bool(solver["static_correction"] if static_correction is None
                                      else static_correction)
        self.basis = ModalBasis.from_model(self.model, self.cutoff_hz, np.vstack([self.law.P, self.law.T]),
                                           self.law.P[STATIC_CORRECTION_ROWS] if self.static_correction else None)
        self.sample_period = 1.0 / self.sample_rate_hz
        self.step = self.sample_period / self.substeps
        self.E, self.G = self.basis.propagators(self.step)
        # Propagator columns (constant, linear and quadratic force) over fractions of the step, for the contact
        # events' correction.
        event_table = np.zeros((self.EVENT_TABLE_INTERVALS + 1, 6, self.basis.n_modes))
        for j in range(1, self.EVENT_TABLE_INTERVALS + 1):
            event_table[j] = self.basis.propagators(self.step * j / self.EVENT_TABLE_INTERVALS)[1].T
        self.rows = np.ascontiguousarray(self.law.P @ self.basis.shapes)
        # The bearings' dampers read the dynamic modes' velocity only. Why: the static-correction modes are light
        # and stiff (29-70 kHz), and an explicit damping force fed back from their own velocity is unstable at the
        # step above a bearing damping of about 2 kN s/m; their velocity is that of the quasi-static residual
        # deflection, a small share of the journal's (docs/solver.md).
        self.rate_rows = self.rows.copy()
        self.rate_rows[Y_BEARING:Y_BEARING + 12, self.basis.n_modes - self.basis.static_modes:] = 0.0
        self.torsion_rows = np.ascontiguousarray(self.law.T @ self.basis.shapes)
        # Modal vectors of the implicit coordinates (V0 . q12 and the 12 bearing translations).
        w = np.array([self.law.mp[P_COS_PHI0], self.law.mp[P_SIN_PHI0], 1.0])
        self.implicit_rows = np.ascontiguousarray(
            np.vstack([w @ self.rows[Y_A:Y_C + 1], self.rows[Y_BEARING:Y_BEARING + 12]]))
        # The implicit springs' force is the parabola through kappa z at t_k-1, t_k, t_k+1: z_k+1 enters with the
        # weight (s + s^2) / 2, i.e. the propagator columns (G1 + G2) / 2, which couple the implicit coordinates.
        g_end = 0.5 * (self.G[:, [1, 3]] + self.G[:, [4, 5]])
        self.implicit_coupling = (self.implicit_rows * g_end[:, 0]) @ self.implicit_rows.T
        # The kernel's copies: the mode axis zero-padded to a multiple of MODE_PADDING (whole vector
        # iterations, no remainder loops) and the propagators stored per coefficient.
        nm = self.basis.n_modes
        self._n_padded = -(-nm // self.MODE_PADDING) * self.MODE_PADDING
        pad = self._pad_modes
        self._kernel_arrays = (pad(self.rows), pad(self.rate_rows), pad(self.torsion_rows), pad(self.implicit_rows),
                               pad(self.E.T), pad(np.hstack([self.G, g_end]).T), pad(event_table),
                               pad(self.basis.static_modal_force))
        self.pinion_teeth = self.model.geometry.pinion_teeth
        self.sensors = sensor_chain(self.model.config, self.step, self.model.geometry)  # None: sensors off
        self._pending_sensors: list = []  # (chunk, capture, first step) run with defer_sensors, oldest first
        self._no_capture = np.empty((1, kernel.N_CAPTURE))
        self._no_samples = np.empty((0, sg.N_CHANNELS))  # settle's output: none
        self._speed = self._check_speed(speed_rpm if speed_rpm is not None else self.model.config["load"]["speed_rpm"])
        self._static_eta = None  # the static equilibrium's modal coordinates, once reset has computed them
        self.reset()

    MODE_PADDING = 4  # one AVX2 vector of doubles
    # The event table's resolution in the step fraction; linear interpolation between its points is exact to
    # ~(w h / J)^2 / 8 of the correction (2e-4 for the fastest retained mode at the default step and J = 32).
    EVENT_TABLE_INTERVALS = 32

    def _pad_modes(self, a: np.ndarray) -> np.ndarray:
        """``a`` with its last (mode) axis zero-padded to the kernel's length."""
        out = aligned_zeros(a.shape[:-1] + (self._n_padded,))
        out[..., :a.shape[-1]] = a
        return out

    # -- state ------------------------------------------------------------------------------------------------
    def reset(self, initial: str = "static") -> None:
        """Back to t = 0 from the static equilibrium ('static') or from rest at zero deflection ('zero')."""
        with one_blas_thread():
            self._reset(initial)

    def _reset(self, initial: str) -> None:
        nm = self.basis.n_modes
        # The kernel works on the padded vectors; eta, eta_dot, ge_prev and ge_prev2 are views of their retained
        # modes.
        self._modal_state = aligned_zeros((4, self._n_padded))
        self.eta, self.eta_dot, self.ge_prev, self.ge_prev2 = (v[:nm] for v in self._modal_state)
        self.y_prev = np.zeros(N_PROJ)
        self.kappa_prev = np.zeros(13)
        self.mesh_history = np.zeros((2, kernel.N_MESH_HISTORY))
        self.clock = np.zeros(5)
        if initial == "static":
            if self._static_eta is None:  # the model never changes: computed once
                self._static_eta = self.basis.project(self.model, self.model.static_equilibrium())
            self.eta[:] = self._static_eta
        elif initial != "zero":
            raise ValueError(f"initial: got {initial!r}; accepted: 'static' or 'zero'")
        self.samples_done = 0
        self._pending_sensors = []
        if getattr(self, "sensors", None) is not None:
            self.sensors.reset()

    def restart(self) -> None:
        """Back to the static equilibrium at the current time and speed (after a blow-up): time stays monotonic."""
        self.complete_sensors()
        done = self.samples_done
        sensors, self.sensors = self.sensors, None
        self.reset("static")
        self.samples_done = done
        self.sensors = sensors
        if sensors is not None:
            sensors.restart()  # the DAQ clock goes on

    @property
    def time(self) -> float:
        return self.samples_done * self.sample_period

    @property
    def speed_rpm(self) -> float:
        return self._speed

    @property
    def mesh_phase(self) -> float:
        """Mesh phase at the current time, rad in [0, 2 pi): a Poincare strobe falls at each wrap."""
        return float(self.clock[1])

    @speed_rpm.setter
    def speed_rpm(self, value: float) -> None:
        self._speed = self._check_speed(value)

    def _check_speed(self, value) -> float:
        value = float(value)
        if not (math.isfinite(value) and 0.0 <= value <= self.max_speed_rpm):
            raise ConfigError(f"speed_rpm: got {value!r}; accepted: [0, {self.max_speed_rpm:g}] r/min")
        return value

    def get_state(self) -> dict:
        return {"eta": self.eta.copy(), "eta_dot": self.eta_dot.copy(), "ge_prev": self.ge_prev.copy(),
                "ge_prev2": self.ge_prev2.copy(), "y_prev": self.y_prev.copy(), "kappa_prev": self.kappa_prev.copy(),
                "mesh_history": self.mesh_history.copy(), "clock": self.clock.copy(),
                "samples_done": self.samples_done, "speed_rpm": self._speed}

    def set_state(self, state: dict) -> None:
        self.eta[:], self.eta_dot[:], self.ge_prev[:] = state["eta"], state["eta_dot"], state["ge_prev"]
        self.ge_prev2[:] = state["ge_prev2"]
        self.y_prev[:], self.kappa_prev[:] = state["y_prev"], state["kappa_prev"]
        self.mesh_history[:] = state["mesh_history"]
        self.clock[:] = state["clock"]
        self.samples_done = state["samples_done"]
        self._speed = state["speed_rpm"]

    LIVE_FIXED = ("model.fidelity", "solver.sample_rate_hz", "solver.substeps", "solver.modal_cutoff_hz",
                  "solver.static_correction", "solver.implicit_bearings", "shafts.elements")

    def reconfigured(self, overrides) -> "Simulator":
        """A simulator with some parameters changed (dotted overrides, as for ``load_config``), continuing from
        this one's physical state, time, mesh phase and speed: for a node that takes parameter changes live.

        The modal state is carried through the physical DOFs (q = Phi eta, then eta' = Phi'^T M' q), so a change
        that moves the modes (stiffness scales, backlash, case, load) keeps the displacements and velocities of
        the retained modes. The force history restarts (the first step holds its force constant), a numerical
        transient of about 2 % of the DTE amplitude that dies out within a few mesh periods. This simulator is
        left untouched, and a bad value raises ConfigError. The sampling, the reduction and the mesh of the model
        cannot change live (``LIVE_FIXED``)."""
        cfg = _live_config(self.model.config, overrides, self.LIVE_FIXED)
        self.complete_sensors()  # the new chain goes on from this one's state after every chunk so far
        new = Simulator(cfg, speed_rpm=self._speed, cutoff_hz=self.cutoff_hz, sample_rate_hz=self.sample_rate_hz,
                        substeps=self.substeps, implicit_contacts=self.implicit_contacts,
                        contact_events=self.contact_events)
        q, qd = self.physical_state()
        new.eta[:] = new.basis.project(new.model, q)
        new.eta_dot[:] = new.basis.project(new.model, qd)
        new.clock[:] = self.clock
        new.clock[2] = 0.0  # no force history yet
        new.samples_done = self.samples_done
        if self.sensors is not None and new.sensors is not None:  # the DAQ clock and the filters go on
            new.sensors = new.sensors.carried_on_from(self.sensors)
        return new

    def physical_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, q') of all DOFs (m, rad; m/s, rad/s) reconstructed from the retained modes."""
        return self.basis.shapes @ self.eta, self.basis.shapes @ self.eta_dot

    # -- running ----------------------------------------------------------------------------------------------
    def _chunk_request(self, n_samples, speed_end_rpm) -> tuple[int, float, float]:
        """Validated (n_samples, start speed, end speed) of a :meth:`run` call."""
        n_samples = int(n_samples)
        if n_samples < 1:
            raise ValueError(f"n_samples: got {n_samples}; accepted: >= 1")
        start = self._speed
        return n_samples, start, start if speed_end_rpm is None else self._check_speed(speed_end_rpm)

    def run(self, n_samples: int, speed_end_rpm: float | None = None, defer_sensors: bool = False) -> Chunk:
        """Advance ``n_samples`` output samples; the speed ramps linearly to ``speed_end_rpm`` if given.

        With the sensors on, ``defer_sensors`` leaves the chunk's sensor rows to :meth:`complete_sensors` (which a
        node calls in its own thread while the kernel runs the next chunk in another); otherwise they are there."""
        n_samples, start, end = self._chunk_request(n_samples, speed_end_rpm)
        out = np.empty((n_samples, sg.N_CHANNELS))
        buffer, captured = self.sensors.capture_buffer(n_samples * self.substeps) if self.sensors is not None \
            else (None, self._no_capture)
        t0 = self.time
        strobes, m = self._run_kernel(n_samples, start, end, out, captured)
        first_step = (self.samples_done - n_samples) * self.substeps
        time = t0 + self.sample_period * np.arange(n_samples)
        chunk = Chunk(time, out, strobes[:m, 0].copy(), strobes[:m, 1:].copy())
        if self.sensors is not None:
            self._pending_sensors.append((chunk, buffer, first_step))
            if not defer_sensors:
                self.complete_sensors(chunk)
        return chunk

    def settle(self, n_samples: int) -> None:
        """Advance ``n_samples`` samples at the current speed and keep nothing of them (a sweep step's settling):
        the state evolves exactly as under :meth:`run`, checked for blow-up at each sample, but no sample row is
        written. With the sensors on it is :meth:`run` (the sensor chain must see every step)."""
        if self.sensors is not None:
            self.run(n_samples)
            return
        n_samples, start, end = self._chunk_request(n_samples, None)
        self._run_kernel(n_samples, start, end, self._no_samples, self._no_capture)

    def _run_kernel(self, n_samples, start, end, out, captured) -> tuple[np.ndarray, int]:
        """One kernel call over ``n_samples`` (rows into ``out``, unless it has none): (strobe rows, how many).
        A failed call leaves the state as it was and raises SimulationDiverged."""
        duration = n_samples * self.sample_period
        capacity = int(math.ceil(duration * self.pinion_teeth * max(start, end) / 60.0)) + 2
        strobes = np.empty((capacity, 1 + sg.N_CHANNELS))
        self.clock[0] = self.time
        saved = self.get_state()
        law = self.law
        rows, vrows, trows, irows, E, G, event_table, g_static = self._kernel_arrays
        eta, eta_dot, ge_prev, ge_prev2 = self._modal_state
        status, where, t_fail = kernel.run_chunk(
            n_samples, self.substeps, self.step, float(self.pinion_teeth), start, end,
            rows, vrows, trows, irows, self.implicit_coupling, self.IMPLICIT_MODES[self.implicit_contacts],
            int(self.contact_events),
            eta, eta_dot, ge_prev, ge_prev2, self.y_prev, self.kappa_prev, self.mesh_history, self.clock, E, G,
            event_table, g_static, law.mp, law.table, law.bk, law.bc, law.bcl, self.bound, int(self.faulty),
            self.fault_parameters, out, strobes, int(self.sensors is not None), captured)
        if status != kernel.STATUS_OK:
            self.set_state(saved)  # the failed chunk is discarded
            raise self._diverged(status, where, t_fail)
        self._speed = end
        self.samples_done += n_samples
        return strobes, int(self.clock[3])

    def complete_sensors(self, chunk: Chunk | None = None) -> Chunk | None:
        """Compute the sensor rows of the chunks run with ``defer_sensors``, in the order they ran, up to
        ``chunk`` (every one: None); a chunk that has them already is left as it is. Safe beside a :meth:`run`
        in another thread (it touches only the sensor chain and the finished chunks)."""
        if chunk is not None and chunk.sensor_time is not None:
            return chunk
        while self._pending_sensors:
            done, buffer, first_step = self._pending_sensors.pop(0)
            done.sensor_time, done.sensor_data = self.sensors.process(buffer, first_step)
            if done is chunk:
                break
        return chunk

    def run_for(self, duration_s: float, speed_end_rpm: float | None = None) -> Chunk:
        return self.run(max(1, int(round(duration_s * self.sample_rate_hz))), speed_end_rpm)

    def run_mesh_periods(self, n_periods: float) -> Chunk:
        """Run ``n_periods`` mesh periods at the current (constant) speed."""
        if self._speed <= 0:
            raise ValueError("run_mesh_periods needs a positive speed")
        f_mesh = self.model.geometry.mesh_frequency_hz(self._speed)
        return self.run_for(n_periods / f_mesh)

    def _diverged(self, status: int, where: int, t: float) -> SimulationDiverged:
        if status == kernel.STATUS_STROBE_OVERFLOW:
            return SimulationDiverged(t, "strobe buffer", "overflowed (internal error)")
        label = PROJECTION_LABELS[where] if where >= 0 else "state"
        reason = ("became non-finite" if status == kernel.STATUS_NONFINITE
                  else f"exceeded the bound set by solver.max_displacement = {self.max_displacement:g} m")
        return SimulationDiverged(t, label, reason)

    # -- description --------------------------------------------------------------------------------------------
    def summary(self) -> dict:
        return {"retained_modes": self.basis.n_modes, "uncoupled_modes_dropped": self.basis.uncoupled_dropped,
                "modal_cutoff_hz": self.cutoff_hz,
                "highest_retained_mode_hz": self.basis.highest_retained_mode_hz,
                "static_correction_modes": self.basis.static_modes,
                "step_s": self.step, "sample_rate_hz": self.sample_rate_hz, "substeps": self.substeps}


class LumpedStream:
    """The 1-DOF transmission-error model (``model.fidelity: lumped``) behind the :class:`Simulator` interface.

    Built from the same gear and mesh parameters: m_e from the gear bodies' polar inertias and base radii, the
    static force F = T / (rb1 cos(beta_b)), the TVMS shape, backlash and transmission error of the config. It has
    no shafts or bearings, so the torsion and bearing channels are zero and the centre distance is the nominal
    one; its mesh damping acts at all times (Kahraman & Singh form)."""

    def __init__(self, model: GearboxModel | dict, speed_rpm: float | None = None,
                 sample_rate_hz: float | None = None, substeps: int | None = None):
        from ..model.lumped import LumpedParameters, LumpedSimulator

        self.model = model if isinstance(model, GearboxModel) else GearboxModel(model)
        mesh = self.model.mesh
        solver = self.model.config["solver"]
        self.sample_rate_hz = float(sample_rate_hz or solver["sample_rate_hz"])
        self.substeps = int(substeps or solver["substeps"])
        self.sample_period = 1.0 / self.sample_rate_hz
        self.step = self.sample_period / self.substeps
        self.max_speed_rpm = self.model.config["load"]["max_speed_rpm"]
        self.params = LumpedParameters(
            equivalent_mass=self.model.equivalent_mass, mesh_stiffness_mean=mesh.stiffness_mean,
            mesh_stiffness_amplitude=mesh.stiffness_amplitude, mesh_damping=mesh.damping,
            half_backlash=mesh.half_backlash, static_force=mesh.drive_sign * self.model.static_mesh_force,
            te_amplitude=mesh.te_amplitude, te_phase=mesh.te_phase, stiffness_table=mesh.tvms_table)
        self._sim = LumpedSimulator(self.params, self.sample_period, self.substeps,
                                    max_displacement=solver["max_displacement"])
        self._initial_state = self._sim.state  # the static equilibrium
        self._speed = Simulator._check_speed(self, speed_rpm if speed_rpm is not None
                                             else self.model.config["load"]["speed_rpm"])
        self.samples_done = 0

    _check_speed = Simulator._check_speed
    _chunk_request = Simulator._chunk_request
    speed_rpm = Simulator.speed_rpm
    time = Simulator.time
    run_for = Simulator.run_for
    run_mesh_periods = Simulator.run_mesh_periods

    def reset(self) -> None:
        self._sim.reset(state=self._initial_state)
        self.samples_done = 0

    def restart(self) -> None:
        self._sim.reset(state=self._initial_state, time=self.time)

    def reconfigured(self, overrides) -> "LumpedStream":
        """As :meth:`Simulator.reconfigured`: the new parameters continue from this state, time and phase."""
        cfg = _live_config(self.model.config, overrides, Simulator.LIVE_FIXED)
        new = LumpedStream(cfg, speed_rpm=self._speed, sample_rate_hz=self.sample_rate_hz, substeps=self.substeps)
        new._sim.reset(state=self._sim.state, time=self.time, mesh_phase=self._sim.mesh_phase)
        new.samples_done = self.samples_done
        return new

    @property
    def mesh_phase(self) -> float:
        return float(self._sim.mesh_phase)

    sensors = None

    def complete_sensors(self, chunk: Chunk | None = None) -> Chunk | None:
        return chunk

    def _row(self, x: float, v: float, phase: float, speed_rpm: float) -> np.ndarray:
        """One output row from the 1-DOF state (the lumped model's own force law)."""
        p = self.params
        row = np.zeros(sg.N_CHANNELS)
        k = float(p.mesh_stiffness(phase))
        f = dead_zone(x, p.half_backlash)
        row[sg.COL_DTE], row[sg.COL_DTE_RATE] = x, v
        row[sg.COL_MESH_STIFFNESS] = k
        row[sg.COL_MESH_FORCE] = k * f + p.mesh_damping * v
        row[sg.COL_CONTACT_STATE] = np.sign(f)
        row[sg.COL_MESH_PHASE] = phase
        row[sg.COL_SPEED] = speed_rpm
        row[sg.COL_TOOTH_STIFFNESS_FACTOR] = 1.0
        return row

    def settle(self, n_samples: int) -> None:
        """As :meth:`Simulator.settle` (here a :meth:`run` whose rows are dropped)."""
        self.run(n_samples)

    def run(self, n_samples: int, speed_end_rpm: float | None = None, defer_sensors: bool = False) -> Chunk:
        """As :meth:`Simulator.run`; the lumped model has no bearings, so no sensor rows (``defer_sensors`` is
        accepted for the same interface)."""
        n_samples, start, end = self._chunk_request(n_samples, speed_end_rpm)
        f_mesh = self.model.geometry.mesh_frequency_hz
        t0 = self.time
        first = self._row(*self._sim.state, self._sim.mesh_phase, start)
        try:
            r = self._sim.run_chunk(n_samples, f_mesh(start), f_mesh(end))
        except RuntimeError as exc:
            raise SimulationDiverged(self._sim.time, "lumped transmission error", str(exc)) from None
        # The lumped integrator reports the state at the END of each sample interval; shift by one so that a
        # row is the state at the start of its interval, as for the FE simulator.
        data = np.zeros((n_samples, sg.N_CHANNELS))
        for name in ("dte", "dte_rate", "mesh_stiffness", "mesh_force", "contact_state", "mesh_phase"):
            data[1:, sg.CHANNEL_INDEX[name]] = r[name][:-1]
        data[1:, sg.COL_SPEED] = r["mesh_frequency_hz"][:-1] * 60.0 / self.model.geometry.pinion_teeth
        data[0] = first
        data[:, sg.COL_BACKLASH] = 2.0 * self.params.half_backlash
        data[:, sg.COL_CENTRE_DISTANCE] = self.model.mesh.centre_distance
        data[:, sg.COL_TOOTH_STIFFNESS_FACTOR] = 1.0
        strobes = np.zeros((len(r["strobe_time"]), sg.N_CHANNELS))
        strobes[:, sg.COL_DTE] = r["strobe_state"][:, 0]
        strobes[:, sg.COL_DTE_RATE] = r["strobe_state"][:, 1]
        strobes[:, sg.COL_SPEED] = np.interp(r["strobe_time"], r["time"], data[:, sg.COL_SPEED]) \
            if len(r["strobe_time"]) else 0.0
        strobes[:, sg.COL_BACKLASH] = 2.0 * self.params.half_backlash
        strobes[:, sg.COL_CENTRE_DISTANCE] = self.model.mesh.centre_distance
        self._speed = end
        self.samples_done += n_samples
        return Chunk(t0 + self.sample_period * np.arange(n_samples), data, r["strobe_time"], strobes)


def make_simulator(cfg: dict | GearboxModel, **kwargs) -> Simulator | LumpedStream:
    """The simulator of the configured fidelity (``model.fidelity``), from a config or an assembled model."""
    config = cfg.config if isinstance(cfg, GearboxModel) else cfg
    if config["model"]["fidelity"] == "lumped":
        kwargs.pop("cutoff_hz", None)
        return LumpedStream(cfg, **kwargs)
    return Simulator(cfg, **kwargs)
