"""``rdht demo``: design on a Table I plant and compare the sampled closed loops."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rdht.cli.common import add_number

#: ``rdht demo`` in ``rdht --help``
HELP = "design on a Table I plant and compare closed loops"


DT_S = 1e-3
RMS_WINDOW_S = 0.2  # the transient every loop here is compared over


@dataclass(frozen=True)
class DemoRow:
    """One controller's setpoint step in ``rdht demo``: overshoot, 2 % settling time and RMS
    deviation from the target response."""

    name: str
    overshoot_percent: float
    settling_time_s: float  # NaN: still outside the 2 % band at the end of the record
    rms_vs_target: float


def record_length_s(plant) -> float:
    """Long enough for the slowest response compared here, the open loop, to settle: its
    envelope reaches 2 % at tau + ln(50) / (zeta w); twice that, and at least 0.2 s."""
    return max(0.2, 2.0 * (plant.delay_s + math.log(50.0) / (plant.zeta * plant.omega_rad_s)))


def demo_rows(
    hose_cm: int, target_freq_hz: float, target_zeta: float, record_s: float | None = None
) -> tuple[list[DemoRow], float]:
    """The rows of the demo table and the record length used (s)."""
    from rdht.control import analysis
    from rdht.control.controller import TorqueController
    from rdht.control.tuning import target_model, tune
    from rdht.model.plant import PlantModel

    plant = PlantModel.from_table1(hose_cm)
    record_s = record_length_s(plant) if record_s is None else record_s
    n = round(record_s / DT_S)
    r = np.ones(n)
    t = np.arange(n) * DT_S
    target = target_model(plant, target_freq_hz, target_zeta)
    t_fine = np.arange(0.0, record_s, 1e-5)
    mt = analysis.step_metrics(t_fine, target.step_response(t_fine))
    rows = [DemoRow("target G_t (8)", mt.overshoot_percent, mt.settling_time_s, 0.0)]
    cases = [
        ("open loop (T_d = T_sp)", None),
        ("Smith + PID, exact discrete design", TorqueController.design(plant, target_freq_hz, target_zeta)),
        ("Smith + PID, Tustin of (5)", TorqueController(tune(plant, target_freq_hz, target_zeta), model=plant)),
        (
            "Smith + PID, delay rounded",
            _quiet(lambda: TorqueController.design(plant, target_freq_hz, target_zeta, delay_handling="round")),
        ),
        ("PID without predictor", TorqueController.design(plant, target_freq_hz, target_zeta, smith=False)),
    ]
    ref = target.step_response(t)
    window = t < RMS_WINDOW_S
    for name, ctl in cases:
        y = plant.discretize(DT_S).simulate(r) if ctl is None else analysis.simulate_loop(ctl, plant, r).output
        m = analysis.step_metrics(t, y)
        rms = float(np.sqrt(np.mean((y[window] - ref[window]) ** 2)))
        rows.append(DemoRow(name, m.overshoot_percent, m.settling_time_s, rms))
    return rows, record_s


def _cmd_demo(args) -> int:
    from rdht.model.plant import PlantModel

    plant = PlantModel.from_table1(args.hose_cm)
    rows, record_s = demo_rows(args.hose_cm, args.target_freq_hz, args.target_zeta)
    print(
        f"plant (Table I, {args.hose_cm} cm): w = {plant.freq_hz:.2f} Hz, zeta = {plant.zeta:.4f}, "
        f"tau = {plant.delay_s * 1e3:.2f} ms; target w_t = {args.target_freq_hz:.4g} Hz, "
        f"xi_t = {args.target_zeta:.4g}"
    )
    print(
        f"unit step, {record_s * 1e3:.0f} ms record at {DT_S * 1e3:g} ms; settling: last exit of the 2 % band; "
        f"RMS over the first {RMS_WINDOW_S * 1e3:.0f} ms"
    )
    print(f"{'loop':<36}{'overshoot %':>12}{'settling ms':>13}{'RMS vs G_t':>12}")
    for row in rows:
        settle = f"{row.settling_time_s * 1e3:.1f}" if math.isfinite(row.settling_time_s) else "not settled"
        print(f"{row.name:<36}{row.overshoot_percent:>12.2f}{settle:>13}{row.rms_vs_target:>12.4f}")
    return 0


def _quiet(make):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return make()


def add_arguments(p) -> None:
    """Register the flags of ``rdht demo`` on its parser ``p``."""
    p.add_argument("--hose-cm", type=int, default=150, choices=[100, 150, 200], help="Table I plant (default 150)")
    add_number(p, "--target-freq-hz", default=25.0, help="closed-loop natural frequency, Hz (default 25)")
    add_number(
        p, "--target-zeta", default=math.sqrt(0.5), help="closed-loop damping ratio (default 1/sqrt(2) = 0.7071)"
    )
    p.set_defaults(func=_cmd_demo)
