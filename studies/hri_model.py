"""Why the interaction model's onsets were off the twin's, and what the joint model is now: the
coupled-stability onset (the arm stiffness where the loop with an elbow arm, J = 0.04 kg m^2,
turns unstable) at three arm dampings, for both structures designed on Table I's 150 cm plant,
computed five ways:

- the lumped-spring model: the output side's stiffness (output cylinders and belts in series
  with half the hose) given, the motor side's inertia and damping solved from the plant's pole,
  so that all of the mode's damping sits on the motor side, to ground;
- the joint model of ``rdht hri``: the motor side from the twin's parts (rotor, pulley, the
  lines' fluid; the motor's viscous friction and the lines' flow resistance), the transmission's
  stiffness and loss from the plant's pole;
- the twin linearised (``rdht.twin.linear``: the distributed line, the current loop, the
  cylinders' Kelvin-Voigt losses, the hose wall's loss) with its Coulomb friction as a describing-function damper, and with its
  Dahl friction's full describing function (spring and damper);
- the twin itself, kicked runs (``rdht.twin.hri.kicked_run``), bisected.

The friction's amplitudes are the kicked run's at the twin's onset. Also printed: the
frequency of the mode that turns unstable, and what the linearised twin's onset does when its
line is discretised coarser, its cylinders' Kelvin-Voigt losses, its hose wall's loss or its
current loop removed. About a minute.

    python studies/hri_model.py
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rdht import PlantModel, TorqueController
from rdht.control import interaction as I
from rdht.twin import Bench
from rdht.twin import linear as L
from rdht.twin.hri import _bisect, dahl_describing_function, kicked_run, output_side
from rdht.twin.human import JointArm
from rdht.twin.params import paper_bench

PLANT = PlantModel(32.02, 0.0831, 0.00325)
PARAMS = paper_bench(1.5)
INERTIA = 0.04
DAMPINGS = (0.1, 0.15, 0.2)
R = dataclasses.replace


def lumped_spring_side(v: float) -> I.OutputSide:
    """The lumped-spring model's output side at velocity amplitude ``v`` (Coulomb's limit)."""
    t, o = PARAMS.transmission, PARAMS.output
    twin = output_side(PARAMS, v)
    k = 2.0 * t.torque_per_pa_m3**2 / (t.output_side_compliance_m3_pa + 0.5 * t.hose_compliance_m3_pa)
    b2 = o.lever_m**2
    return I.OutputSide(
        k,
        o.link_inertia_kg_m2,
        twin.damping_nms_per_rad + twin.friction_damping_nms_per_rad,
        o.load_cell_stiffness_n_m * b2,
        o.load_cell_damping_n_s_m * b2,
        o.handle_mass_kg * b2,
    )


def linearised_twin(params, v: float, a: float, dahl: bool):
    """The twin's parameters with each friction replaced by its describing function at angle
    amplitude ``a`` and velocity amplitude ``v``: a viscous part and, with ``dahl``, the Dahl
    model's in-phase part as the linear model's pre-sliding spring (F_c / theta_c)."""
    t, o, m = params.transmission, params.output, params.motor
    f_o = t.output_coulomb_friction_nm + o.bearing_coulomb_friction_nm
    f_m = m.coulomb_friction_nm + t.input_coulomb_friction_nm
    k_o, q_o = dahl_describing_function(f_o, t.output_friction_break_away_rad, a if dahl else math.inf)
    k_m, q_m = dahl_describing_function(f_m, m.friction_break_away_rad, a if dahl else math.inf)
    t2 = R(
        t,
        input_coulomb_friction_nm=0.0,
        output_coulomb_friction_nm=k_o,
        output_friction_break_away_rad=1.0,
        output_viscous_friction_nm_s_rad=t.output_viscous_friction_nm_s_rad + q_o / v,
    )
    m2 = R(
        m,
        coulomb_friction_nm=k_m,
        friction_break_away_rad=1.0,
        viscous_friction_nm_s_rad=m.viscous_friction_nm_s_rad + q_m / v,
    )
    return R(params, transmission=t2, output=R(o, bearing_coulomb_friction_nm=0.0), motor=m2)


def linear_radius(params, ctl, k: float, b: float) -> float:
    """The sampled loop's largest pole with the linearised twin, the conserved fluid volume's
    mode (exactly 1) left out."""
    lev = params.output.lever_m
    lm = L.linear_model(params, INERTIA / lev**2, b / lev**2, k / lev**2)
    return float(I._closed_loop_radius(lm.a[None], lm.b[None], lm.c[0], ctl, lm.delay_s)[0]) - 1e-9


def model_radius(side: I.OutputSide, ctl, k: float, b: float) -> float:
    """The joint model's largest pole with the arm."""
    return float(I.JointModel(PLANT, side).coupled_poles(ctl, (np.array([k]), np.array([b]), np.array([INERTIA])))[0])


def unstable_mode_hz(side: I.OutputSide, ctl, k: float, b: float) -> float:
    """The frequency of the joint model's largest closed-loop pole (Hz)."""
    jm = I.JointModel(PLANT, side)
    a, bb, c = jm._continuous(np.array([k]), np.array([b]), np.array([INERTIA]))
    lam = np.linalg.eigvals(I._closed_loop_matrix(a, bb, c, ctl, PLANT.delay_s)[0])
    top = lam[np.argmax(np.abs(lam))]
    return abs(np.angle(top)) / (2 * math.pi * ctl.dt)


def onset(fn, *args) -> float:
    """The arm stiffness where ``fn(*args, k, b) >= 1`` starts, 5-300 Nm/rad (``args`` end
    with b)."""
    *head, b = args
    return _bisect(lambda k: fn(*head, k, b) >= 1.0, 5.0, 300.0, 30)


def twin_onset(bench, ctl, b: float) -> tuple[float, float, float]:
    """The twin's onset at damping ``b`` by kicked runs, and the velocity and angle amplitudes
    of the motion there."""
    seen = []

    def unstable(k):
        run = kicked_run(bench, ctl, JointArm(k, b, INERTIA))
        seen.append((run.velocity_amplitude_rad_s, run.angle_amplitude_rad))
        return run.growth_rate_per_s >= 0.0

    kt = _bisect(unstable, 30.0, 130.0, 7)
    v, a = np.mean(seen[-2:], axis=0)  # the two runs nearest the onset: the motion there
    return kt, float(v), float(a)


def structure_report(structure: str) -> None:
    """Print one structure's onsets five ways and the linearised twin's sensitivities."""
    ctl = TorqueController.design(
        PLANT, target_freq_hz=25.0, target_zeta=0.7071, dt=1e-3, torque_limit=19.6, structure=structure
    )
    bench = Bench(PARAMS, seed=0, noise=False)
    print(f"{structure}: onsets (Nm/rad), arm J = {INERTIA} kg m^2")
    print("  B      lumped spring  joint model  lin. twin Coulomb  lin. twin Dahl  twin   (run's V, A)")
    amplitudes = {}
    for b in DAMPINGS:
        kt, v, a = twin_onset(bench, ctl, b)
        amplitudes[b] = v, a
        old = onset(model_radius, lumped_spring_side(v), ctl, b)
        new = onset(model_radius, output_side(PARAMS, v, a), ctl, b)
        lin_c = onset(linear_radius, linearised_twin(PARAMS, v, a, False), ctl, b)
        lin_d = onset(linear_radius, linearised_twin(PARAMS, v, a, True), ctl, b)
        print(
            f"  {b:<5g}  {old:13.1f}  {new:11.1f}  {lin_c:17.1f}  {lin_d:14.1f}  {kt:5.1f}  ({v:.2f} rad/s, {a:.3f} rad)"
        )
    b = DAMPINGS[0]
    v, a = amplitudes[b]
    side = output_side(PARAMS, v, a)
    k_on = onset(model_radius, side, ctl, b)
    print(f"  the mode that turns unstable at B = {b:g}: {unstable_mode_hz(side, ctl, k_on, b):.1f} Hz")
    base = linearised_twin(PARAMS, v, a, False)
    t = base.transmission
    variants = {
        "as above (Coulomb)": base,
        "2 line segments per metre": R(base, transmission=R(t, line_segments_per_metre=2.0, line_segments_min=2)),
        "no Kelvin-Voigt loss": R(base, transmission=R(t, input_side_loss_s=0.0, output_side_loss_s=0.0)),
        "no hose-wall loss": R(base, transmission=R(t, hose_wall_loss_s=0.0)),
        "current loop 1 us": R(base, motor=R(base.motor, current_loop_time_constant_s=1e-6)),
    }
    for name, p in variants.items():
        print(f"  linearised twin, {name}: {onset(linear_radius, p, ctl, b):.1f} at B = {b:g}")


def main() -> None:
    """The joint model's parameters for Table I's plant, then both structures' reports."""
    ident = I.JointModel(PLANT, output_side(PARAMS)).identified
    lumped = I.JointModel(PLANT, lumped_spring_side(math.inf)).identified
    print(f"joint model on Table I's 150 cm plant: {ident}")
    print(f"lumped-spring model: {lumped}")
    for structure in ("smith", "filtered_smith"):
        structure_report(structure)


if __name__ == "__main__":
    main()
