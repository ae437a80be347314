"""Changing conditions on the twin: a scenario scripts how the bench's physical parameters move
during a run (a posture or load change, a warm-up drift, a transport-delay step).

A scenario is the base bench (one hose length) plus timed events. Each event sets some
parameters, as factors of the base bench's values (``*_scale``) or as an added delay
(``extra_delay_ms``), reached either at once or along a linear ramp. The compiled physics
(:mod:`.physics`) is resumable: its state, command ring and tick counter carry over, so a
scenario runs as piecewise-constant parameter segments one after another (a ramp in steps of
:data:`RAMP_STEP_S`), with the same arrays and no change to the kernel.

Scenario files (JSON)::

    {"format": "rdht-scenario", "version": 1,
     "name": "my-scenario", "description": "...",          # description optional
     "hose_cm": 150, "duration_s": 30,
     "events": [{"t_s": 10, "ramp_s": 0,                   # ramp_s optional, default 0
                 "set": {"output_stiffness_scale": 0.7, "extra_delay_ms": 2}}]}

``set`` keys and their ranges are :data:`KEYS`. Events must be in time order and finish
(``t_s + ramp_s``) within the run; a value holds until a later event changes it.
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass, field, replace

import numpy as np

from rdht import _files
from rdht._validate import InputError

from . import physics
from .live import LiveTwin
from .params import TwinParams, paper_bench

FORMAT = "rdht-scenario"
VERSION = 1
#: a ramp advances in parameter steps of this length, s (the frequency then moves by
#: well under 0.1 % per step for the presets' drifts)
RAMP_STEP_S = 0.05
#: scenario keys -> (range of the value, what it changes). Ranges are the twin's physical
#: range: a factor beyond them leaves the bench the twin models (a hose that is not a hose,
#: a delay longer than the predictor's delay line is meant for)
KEYS: dict[str, tuple[tuple[float, float], str]] = {
    "output_stiffness_scale": ((0.25, 4.0), "output-side cylinder/belt/diaphragm stiffness, x base"),
    "input_stiffness_scale": ((0.25, 4.0), "input-side cylinder/belt/diaphragm stiffness, x base"),
    "link_inertia_scale": ((0.25, 4.0), "output link inertia, x base"),
    "bulk_modulus_scale": ((0.1, 2.0), "effective bulk modulus of fluid, air and hose wall, x base"),
    "viscosity_scale": ((0.2, 5.0), "fluid viscosity, x base"),
    "extra_delay_ms": ((0.0, 10.0), "transport delay added to the command path, ms"),
}
_NEUTRAL = {k: (0.0 if k == "extra_delay_ms" else 1.0) for k in KEYS}
_TOP_KEYS = {"format", "version", "name", "description", "hose_cm", "duration_s", "events"}
_EVENT_KEYS = {"t_s", "ramp_s", "set"}
_HOSE_CM_RANGE = (10.0, 2000.0)  # as rdht bench chirp: the twin is lumped beyond
_MAX_DURATION_S = 24 * 3600.0


@dataclass(frozen=True)
class Event:
    """At ``t_s`` (s), start moving the parameters in ``values`` linearly to their new values,
    reached at ``t_s + ramp_s`` (``ramp_s`` = 0: a step)."""

    t_s: float
    values: dict
    ramp_s: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A run of ``duration_s`` seconds on the bench with a ``hose_cm`` hose, with ``events``."""

    name: str
    duration_s: float
    events: tuple[Event, ...] = ()
    hose_cm: float = 150.0
    description: str = ""
    base: TwinParams | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        _check_scenario(self, where=f"scenario {self.name!r}")

    @property
    def base_params(self) -> TwinParams:
        """The twin's parameters before any event (the paper bench at ``hose_cm`` by default)."""
        return self.base or paper_bench(self.hose_cm / 100.0)

    def values_at(self, t_s: float) -> dict:
        """Every key of :data:`KEYS` at time ``t_s`` (s)."""
        v = dict(_NEUTRAL)
        for ev in self.events:
            if t_s < ev.t_s:
                break
            frac = 1.0 if ev.ramp_s == 0.0 else min(1.0, (t_s - ev.t_s) / ev.ramp_s)
            start = dict(v)
            for k, x in ev.values.items():
                v[k] = start[k] + frac * (x - start[k])
        return v

    def params_at(self, t_s: float) -> TwinParams:
        """The twin's parameters at ``t_s`` (s)."""
        return apply_values(self.base_params, self.values_at(t_s))

    def change_times(self) -> tuple[float, ...]:
        """Times (s) at which a parameter segment starts (0 first): every step, and a ramp's
        steps of :data:`RAMP_STEP_S`."""
        ts = {0.0}
        for ev in self.events:
            if ev.ramp_s == 0.0:
                ts.add(ev.t_s)
            else:
                n = max(1, math.ceil(ev.ramp_s / RAMP_STEP_S))
                ts.update(ev.t_s + ev.ramp_s * (j + 1) / n for j in range(n))
        return tuple(sorted(t for t in ts if t < self.duration_s))

    def segments(self, dt_s: float) -> tuple[tuple[int, TwinParams], ...]:
        """(first tick, parameters) of each piecewise-constant segment; a ramp's segment holds
        the value at its end (a staircase that reaches the target exactly)."""
        out = []
        for t in self.change_times():
            k = round(t / dt_s)
            if out and out[-1][0] == k:
                out.pop()
            out.append((k, self.params_at(t + 1e-12)))
        return tuple(out)

    def to_dict(self) -> dict:
        """The scenario file's JSON object (see :func:`from_dict`)."""
        d = {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "hose_cm": self.hose_cm,
            "duration_s": self.duration_s,
            "events": [{"t_s": e.t_s, "ramp_s": e.ramp_s, "set": dict(e.values)} for e in self.events],
        }
        if self.description:
            d["description"] = self.description
        return d


def apply_values(base: TwinParams, v: dict) -> TwinParams:
    """``base`` with the scenario values ``v`` (keys of :data:`KEYS`) applied."""
    t, o = base.transmission, base.output
    t = replace(
        t,
        output_side_stiffness_n_m=t.output_side_stiffness_n_m * v.get("output_stiffness_scale", 1.0),
        input_side_stiffness_n_m=t.input_side_stiffness_n_m * v.get("input_stiffness_scale", 1.0),
        effective_bulk_modulus_pa=t.effective_bulk_modulus_pa * v.get("bulk_modulus_scale", 1.0),
        fluid_viscosity_pa_s=t.fluid_viscosity_pa_s * v.get("viscosity_scale", 1.0),
        delay_constant_s=t.delay_constant_s + 1e-3 * v.get("extra_delay_ms", 0.0),
    )
    o = replace(o, link_inertia_kg_m2=o.link_inertia_kg_m2 * v.get("link_inertia_scale", 1.0))
    return replace(base, transmission=t, output=o)


def _check_scenario(sc: Scenario, where: str) -> None:
    if not isinstance(sc.name, str) or not sc.name:
        raise InputError(f"{where}: name must be a non-empty string, got {sc.name!r}")
    d = _files.json_number(sc.duration_s, f"{where}: duration_s")
    if not 0 < d <= _MAX_DURATION_S:
        raise InputError(f"{where}: duration_s must lie in (0, {_MAX_DURATION_S:g}] s, got {d!r}")
    h = _files.json_number(sc.hose_cm, f"{where}: hose_cm")
    lo, hi = _HOSE_CM_RANGE
    if not lo <= h <= hi:
        raise InputError(f"{where}: hose_cm must lie in [{lo:g}, {hi:g}] cm (the twin is lumped), got {h!r}")
    prev_end = 0.0
    for i, ev in enumerate(sc.events):
        w = f"{where}: events[{i}]"
        t0 = _files.json_number(ev.t_s, f"{w}.t_s")
        r = _files.json_number(ev.ramp_s, f"{w}.ramp_s")
        if not 0 <= t0 < d:
            raise InputError(f"{w}.t_s must lie in [0, duration_s={d:g}) s, got {t0!r}")
        if not (r >= 0 and t0 + r <= d):
            raise InputError(f"{w}.ramp_s must be >= 0 and end within the run (t_s + ramp_s <= {d:g} s), got {r!r}")
        if t0 < prev_end:
            raise InputError(f"{w} starts at {t0:g} s, before the previous event ends ({prev_end:g} s)")
        prev_end = t0 + r
        if not isinstance(ev.values, dict) or not ev.values:
            raise InputError(f"{w}.set must be a non-empty object of parameters, got {ev.values!r}")
        for k, x in ev.values.items():
            if k not in KEYS:
                raise InputError(f"{w}.set has the unknown key {k!r}; the keys are {sorted(KEYS)}")
            x = _files.json_number(x, f"{w}.set.{k}")
            (vlo, vhi), what = KEYS[k]
            if not vlo <= x <= vhi:
                raise InputError(f"{w}.set.{k} must lie in [{vlo:g}, {vhi:g}] ({what}), got {x!r}")


# ---------------------------------------------------------------------------------------------
# presets and files
# ---------------------------------------------------------------------------------------------


def _presets() -> dict[str, Scenario]:
    return {
        "steady": Scenario("steady", 60.0, (), description="no change (the plant the controller was designed for)"),
        "posture": Scenario(
            "posture",
            30.0,
            (Event(10.0, {"output_stiffness_scale": 0.7, "link_inertia_scale": 1.5}),),
            description="posture/load change at 10 s: output-side stiffness x0.7, link inertia x1.5",
        ),
        "warmup": Scenario(
            "warmup",
            30.0,
            (Event(5.0, {"bulk_modulus_scale": 0.28, "viscosity_scale": 0.55}, ramp_s=20.0),),
            description="warm-up from 5 to 25 s: effective bulk modulus x0.28 and viscosity x0.55 "
            "(the plant frequency falls about 15 %)",
        ),
        "delay-step": Scenario(
            "delay-step",
            30.0,
            (Event(10.0, {"extra_delay_ms": 2.0}),),
            description="transport delay +2 ms at 10 s (bus or network)",
        ),
    }


#: the preset scenarios by name
PRESETS: dict[str, Scenario] = _presets()


def from_dict(d, where: str = "scenario") -> Scenario:
    """A :class:`Scenario` from its JSON object; InputError (one sentence) on anything else."""
    if not isinstance(d, dict):
        raise InputError(f"{where} must be a JSON object, got {type(d).__name__}")
    unknown = set(d) - _TOP_KEYS
    if unknown:
        raise InputError(f"{where} has the unknown key(s) {sorted(unknown)}; the keys are {sorted(_TOP_KEYS)}")
    if d.get("format") != FORMAT:
        raise InputError(f'{where}: "format" must be "{FORMAT}", got {d.get("format")!r}')
    if d.get("version") != VERSION:
        raise InputError(f'{where}: "version" must be {VERSION}, got {d.get("version")!r}')
    for k in ("name", "duration_s", "events"):
        if k not in d:
            raise InputError(f'{where}: "{k}" is missing')
    if not isinstance(d["events"], list):
        raise InputError(f'{where}: "events" must be a list, got {d["events"]!r}')
    events = []
    for i, e in enumerate(d["events"]):
        if not isinstance(e, dict):
            raise InputError(f"{where}: events[{i}] must be an object, got {e!r}")
        bad = set(e) - _EVENT_KEYS
        if bad:
            raise InputError(
                f"{where}: events[{i}] has the unknown key(s) {sorted(bad)}; the keys are {sorted(_EVENT_KEYS)}"
            )
        for k in ("t_s", "set"):
            if k not in e:
                raise InputError(f'{where}: events[{i}]."{k}" is missing')
        events.append(Event(e["t_s"], e["set"], e.get("ramp_s", 0.0)))
    desc = d.get("description", "")
    if not isinstance(desc, str):
        raise InputError(f'{where}: "description" must be a string, got {desc!r}')
    try:
        return Scenario(d["name"], d["duration_s"], tuple(events), d.get("hose_cm", 150.0), desc)
    except InputError as exc:  # say which file, not which scenario name
        msg, prefix = str(exc), f"scenario {d['name']!r}"
        raise InputError(where + msg[len(prefix) :] if msg.startswith(prefix) else f"{where}: {msg}") from None


def load(path: str | os.PathLike) -> Scenario:
    """Read a scenario file; InputError naming the file on a bad one."""
    where = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            d = json.load(fh, parse_constant=lambda c: float(c))
    except OSError as exc:
        raise InputError(f"cannot read the scenario file {where}: {exc.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"the scenario file {where} is not valid JSON ({exc})") from None
    return from_dict(d, where=f"scenario file {where}")


def resolve(name_or_path: str, hose_cm: float | None = None) -> Scenario:
    """A preset by name, else a scenario file; ``hose_cm`` replaces a preset's hose length."""
    if name_or_path in PRESETS:
        sc = PRESETS[name_or_path]
        return sc if hose_cm is None else replace(sc, hose_cm=float(hose_cm))
    if name_or_path.endswith(".json") or os.path.exists(name_or_path):
        return load(name_or_path)
    raise InputError(
        f"scenario {name_or_path!r} is neither a preset ({', '.join(PRESETS)}) nor a scenario file (.json)"
    )


# ---------------------------------------------------------------------------------------------
# running: segments one after another, carrying the compiled physics' state
# ---------------------------------------------------------------------------------------------


def _packs(scenario: Scenario, condition, gains, offsets, dt_s: float) -> tuple[list[int], list[np.ndarray], int]:
    starts, packs = [], []
    for k, params in scenario.segments(dt_s):
        starts.append(k)
        packs.append(
            physics.pack(params, condition.mass_kg, condition.damping_n_s_m, condition.stiffness_n_m, gains, offsets)
        )
    n_ring = int(max(p[physics.P.n_ring] for p in packs))
    for p in packs:  # one ring for every segment: only its length must cover the longest delay
        p[physics.P.n_ring] = n_ring
    return starts, packs, n_ring


def switch_pack(p_new: np.ndarray, x: np.ndarray, tick: int) -> None:
    """Make the state ``x`` continue under the packed parameters ``p_new`` at sample ``tick``
    (ring index): the substep counter is re-expressed in the new segment's substeps."""
    x[physics.X.tick] = float(tick) * p_new[physics.P.n_sub]


class ScenarioTwin(LiveTwin):
    """:class:`~rdht.twin.live.LiveTwin` whose parameters follow a :class:`Scenario`: tick k
    runs under the segment that holds k (the state carries over; see :func:`switch_pack`).
    Other arguments as LiveTwin's; the bench's hose is the scenario's."""

    def __init__(self, scenario: Scenario, condition=None, seed: int = 0, noise: bool = True, settle_s: float = 1.0):
        self.scenario = scenario
        super().__init__(scenario.base_params, condition, seed=seed, noise=noise, settle_s=settle_s)
        gains, offsets = (
            (self._p[physics.P.gain_a], self._p[physics.P.gain_b]),
            (
                self._p[physics.P.off_a],
                self._p[physics.P.off_b],
            ),
        )
        starts, packs, n_ring = _packs(scenario, self.condition, gains, offsets, self.dt)
        ring = np.zeros(n_ring)
        for j in range(n_ring):  # the settled commands, at the same ring positions modulo the new length
            ring[(self._k0 - n_ring + j) % n_ring] = self._ring[(self._k0 - n_ring + j) % self._nring]
        self._ring, self._nring = ring, n_ring
        self._starts, self._packs = starts, packs
        self._seg = 0
        self._p = packs[0]
        switch_pack(self._p, self._x, self._k0)
        self._next = starts[1] if len(starts) > 1 else -1

    @property
    def params_now(self) -> TwinParams:
        """The twin's parameters at the current tick."""
        return self.scenario.params_at(self.k * self.dt)

    def tick(self, command_nm: float) -> tuple[float, float]:
        """One tick of :meth:`LiveTwin.tick <rdht.twin.live.LiveTwin.tick>`, under the segment
        that holds it."""
        if self.k == self._next:
            self._seg += 1
            self._p = self._packs[self._seg]
            switch_pack(self._p, self._x, self._k0 + self.k)
            self._next = self._starts[self._seg + 1] if self._seg + 1 < len(self._starts) else -1
        return super().tick(command_nm)


@dataclass(frozen=True)
class PlantTruth:
    """The second-order-plus-delay plant that best describes the linearised twin at one moment
    (the paper's fit of its exact FRF, sampled convention), the reference for estimates."""

    freq_hz: float
    zeta: float
    delay_s: float
    gain: float


@functools.lru_cache(maxsize=256)
def plant_truth(params: TwinParams, condition=None, band_hz: tuple[float, float] = (1.0, 80.0)) -> PlantTruth:
    """Fit of equation (2) to the linearised twin's T_d -> T_p response (exact delay, the 1 kHz
    hold) over ``band_hz``, with unit coherence: what a noise-free identification returns.
    Kept per parameter set (frozen parameters in, a frozen truth out): a scenario holds its
    parameters between events, so its windows ask for few distinct sets."""
    from rdht.ident.fit import fit_sopdt
    from rdht.ident.frf import FrequencyResponse

    from .bench import clamped
    from .linear import condition_model

    cond = condition or clamped(params)
    f = np.linspace(band_hz[0], band_hz[1], 158)
    h = condition_model(params, cond).frequency_response(f)
    frf = FrequencyResponse(f, h, np.ones(f.size), np.full(f.size, 1000), sample_period_s=params.sample_period_s)
    fit = fit_sopdt(frf, band_hz, model="sampled", free_gain=True)
    pl = fit.plant
    return PlantTruth(pl.freq_hz, pl.zeta, pl.delay_s, pl.gain)


def validate_file_text(text: str, where: str = "scenario") -> Scenario:
    """:func:`from_dict` of a JSON text (for tests and tools)."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where} is not valid JSON ({exc})") from None
    return from_dict(d, where)


def run_open_loop(scenario: Scenario, commands, seed: int = 0, noise: bool = True, settle_s: float = 1.0):
    """The open-loop experiment of :meth:`rdht.twin.bench.Bench.run` (clamped, ``commands`` in
    Nm per sample) on the bench whose parameters follow ``scenario``: the compiled physics run
    segment after segment, carrying its state. Sensor errors and noise are seeded as Bench
    seeds them; the run's length is the commands'. Returns a :class:`~rdht.twin.bench.BenchLog`."""
    from .bench import BenchLog

    cmd = np.ascontiguousarray(commands, dtype=float)
    n = cmd.size
    if n < 1 or not np.all(np.isfinite(cmd)):
        raise InputError("the commands must be a non-empty finite sequence")
    run = SegmentedRun(scenario, seed, noise, settle_s, float(cmd[0]))
    log = run.run(cmd, np.zeros(n), run.noise(n), None)
    ch = {name: log[:, i].copy() for i, name in enumerate(physics.CHANNELS)}
    return BenchLog(t_s=np.arange(n) * run.dt, channels=ch)


class SegmentedRun:
    """The compiled physics of a bench whose parameters follow ``scenario``, settled at a
    constant command, then run segment after segment (the state carries over, see
    :func:`switch_pack`), open or closed loop: what :func:`run_open_loop` and the adaptive
    closed loop (:func:`rdht.twin.adaptive_sim.run_scenario`) share. Sensor errors and noise
    are seeded as :class:`~rdht.twin.bench.Bench` seeds them.

    Parameters
    ----------
    scenario : Scenario
    seed : int
    noise : bool
        False: ideal sensors.
    settle_s : float
        How long the bench settles at ``settle_command_nm`` before sample 0, s.
    settle_command_nm : float
    """

    def __init__(self, scenario: Scenario, seed: int, noise: bool, settle_s: float, settle_command_nm: float) -> None:
        from .bench import Bench, clamped

        params = scenario.base_params
        self.bench = Bench(params, seed=seed, noise=noise)
        gains, offsets = self.bench._sensor_cal
        self.dt = params.sample_period_s
        self.starts, self.packs, n_ring = _packs(scenario, clamped(params), gains, offsets, self.dt)
        self.x, _ = physics.initial_state(self.packs[0])
        self.ring = np.zeros(n_ring)
        self.k0 = physics.settle(self.packs[0], self.x, self.ring, settle_command_nm, round(settle_s / self.dt))

    def noise(self, n: int) -> np.ndarray:
        """The sensors' noise of ``n`` samples (pressure A, B in Pa, load cell in N), seeded."""
        return self.bench._noise(n)

    @staticmethod
    def log_buffer(n: int) -> np.ndarray:
        """An empty log of ``n`` samples (samples x :data:`physics.CHANNELS`)."""
        return np.zeros((n, physics.N_CHANNELS))

    def run(self, commands, setpoints, z, controller, cuts=(), at_cut=None, log=None) -> np.ndarray:
        """Run every sample into ``log`` (a new :meth:`log_buffer` when None) and return it.

        ``controller`` None: open loop on ``commands``; else the kernel array of a controller
        stepped inside the physics' loop on ``setpoints``. ``at_cut(k)`` is called after sample
        k - 1 for every k in ``cuts`` (between two samples: where an adaptation installs; the
        log holds every sample before k by then)."""
        n = len(setpoints)
        closed = controller is not None
        ctl = controller if closed else np.zeros(1)
        log = self.log_buffer(n) if log is None else log
        ref = np.zeros(n + 1)
        seg, p = 0, self.packs[0]
        switch_pack(p, self.x, self.k0)
        k, cuts = 0, set(cuts)
        for end in sorted({*(c for c in self.starts if 0 < c < n), *(c for c in cuts if 0 < c < n), n}):
            while seg + 1 < len(self.starts) and self.starts[seg + 1] <= k:
                seg += 1
                p = self.packs[seg]
                switch_pack(p, self.x, self.k0 + k)
            physics.run(
                p, self.x, self.ring, self.k0 + k, commands[k:end], setpoints[k:end], ref[k : end + 1],
                z[k:end], closed, ctl, log[k:end],
            )  # fmt: skip
            k = end
            if at_cut is not None and k in cuts:
                at_cut(k)
        return log
