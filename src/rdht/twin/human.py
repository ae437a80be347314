"""Human arm impedance at the hand, for the paper's three postures (fig. 7) and for a user
moving the link (fig. 8).

Where it sits: on the bench the load cell is at the end of the link and the handle is on the
load cell, so the hand is behind the load cell's compliance (the twin's tip node: the handle
mass plus the hand's mass, on the hand's stiffness and damping to ground or to an imposed
motion). Putting the hand's mass directly on the link instead (the twin's earlier model)
detunes the clamped-designed loop at the resonance (notch 0.2 at 32 Hz, peak 0.73 at 41 Hz).

Values: representative end-point impedances from the human-arm literature: hand stiffness of a
few hundred N/m in relaxed maintained postures, rising by several times with co-contraction
or an extended arm along the force direction; damping 5-40 N s/m; effective hand mass
0.5-2 kg across the arm, up to the whole arm's (3-4 kg) along a straight arm, the long axis of
the endpoint inertia ellipse (Mussa-Ivaldi, Hogan & Bizzi, J. Neurosci. 5(10), 1985; Hogan,
Biol. Cybern. 52, 1985; Tsuji, Morasso, Goto & Ito, Biol. Cybern. 72, 1995; Dolan, Friedman & Nagurka, IEEE T-SMC 23(3), 1993; Hasser &
Cutkosky, a second-order grasp model whose stiffness and damping grow with grip force, Proc.
IEEE Haptics Symp. 2002). These are low-frequency (< 10 Hz) identifications; above ~20 Hz the
hand-arm driving-point impedance (ISO 10068:2012, 10-500 Hz) is no longer a single mass, which
this model does not resolve. The postures are the paper's (fig. 7 caption); which value goes
with which posture is this project's reading of the figure (compliant 1 and 2, stiff 3), not a
measurement.
"""

from __future__ import annotations

from dataclasses import dataclass

from rdht import _validate


@dataclass(frozen=True)
class ArmImpedance:
    """Hand impedance along the link tip's direction of motion."""

    name: str
    mass_kg: float
    damping_n_s_m: float
    stiffness_n_m: float

    def __post_init__(self):
        _validate.non_negative("mass_kg", self.mass_kg)
        _validate.non_negative("damping_n_s_m", self.damping_n_s_m)
        _validate.non_negative("stiffness_n_m", self.stiffness_n_m)


POSTURES = {
    # 1: elbow bent, forearm parallel to the link: motion along the forearm is taken by the
    #    shoulder and elbow together, compliant
    1: ArmImpedance("posture 1 (elbow bent, forearm parallel)", 1.5, 12.0, 250.0),
    # 2: arm straight and parallel to the link: tip motion is across the arm, compliant
    2: ArmImpedance("posture 2 (arm straight, parallel)", 1.2, 15.0, 400.0),
    # 3: arm straight and perpendicular to the link: tip motion pushes along the arm, stiff;
    #    along a straight arm no joint rotates, the segments move together: its mass is the
    #    whole arm's (hand, forearm and upper arm: 5 % of body mass in Winter's segment tables,
    #    Biomechanics and Motor Control of Human Movement: 3.7 kg at 75 kg); its stiffness the
    #    long axis of the endpoint stiffness ellipse, which points along the hand-shoulder line
    #    and grows several-fold with the co-contraction of a firm hold (Mussa-Ivaldi et al.
    #    1985; Gomi & Osu, J. Neurosci. 18(21), 1998): a few thousand N/m
    3: ArmImpedance("posture 3 (arm straight, perpendicular)", 3.7, 40.0, 5000.0),
    # a user imposing a motion: a stiff, well-damped hand following the trajectory
    "moving": ArmImpedance("user moving the link", 1.0, 60.0, 20000.0),
}


# --- a human joint at the output (elbow or wrist on the joint's axis) --------------------------
#
# Ranges about the joint's axis, for the coupled-stability analysis (rdht.control.interaction)
# and the twin's arm. Elbow: stiffness 0.4-130 Nm/rad from a relaxed to a co-contracted elbow
# (the span reported across the elbow-impedance literature, e.g. Bennett, Hollerbach, Xu &
# Hunter, Exp. Brain Res. 88, 1992, during movement; Popescu, Hidler & Rymer, Exp. Brain Res.
# 152, 2003, in goal-directed movements); forearm-and-hand inertia about the elbow 0.04-0.1
# kg m^2 (the limb model of J. Neurosci. 29(40):12606, 2009, doi:10.1523/JNEUROSCI.2826-09.2009,
# Table 1: 0.06 kg m^2); damping B = 0.05 s x K in that same model (Dolan, Friedman & Nagurka,
# IEEE T-SMC 23(3), 1993: joint damping follows stiffness and inertia), so 0.02-6.5 Nm s/rad
# over the stiffness range. Wrist (flexion-extension): passive stiffness about 0.5-1.5 Nm/rad
# rising with co-contraction to about 20 Nm/rad, damping 0.01-0.5 Nm s/rad, hand inertia about
# the wrist 0.001-0.01 kg m^2 (Formica, Charles, Zollo, Guglielmelli, Hogan & Krebs, J.
# Neurophysiol. 108, 2012, passive stiffness; Charles & Hogan, J. Neurophysiol. 107, 2012,
# doi:10.1152/jn.00428.2011, the wrist's inertia, damping and stiffness in one model; Milner &
# Cloutier, Exp. Brain Res. 122, 1998, wrist damping during voluntary movement). These are
# this project's reading of the sources (docs/hri.md lists them); the envelope of both joints is
# what :func:`arm` accepts.

ELBOW = {"stiffness_nm_per_rad": (0.4, 130.0), "damping_nms_per_rad": (0.02, 6.5), "inertia_kgm2": (0.04, 0.1)}
WRIST = {"stiffness_nm_per_rad": (0.5, 20.0), "damping_nms_per_rad": (0.01, 0.5), "inertia_kgm2": (0.001, 0.01)}
ENVELOPES = {"elbow": ELBOW, "wrist": WRIST}
# everything documented: the union of the joints' ranges
DOCUMENTED = {k: (min(e[k][0] for e in ENVELOPES.values()), max(e[k][1] for e in ENVELOPES.values())) for k in ELBOW}


def check_documented(name: str, value, where: str = "") -> float:
    """``value`` of parameter ``name`` (a key of :data:`ELBOW`) as a float, refused in one
    sentence when negative, non-finite or outside the documented human range."""
    v = _validate.non_negative(name, value)
    lo, hi = DOCUMENTED[name]
    if not lo <= v <= hi:
        raise _validate.InputError(
            f"{where}{name} = {v:g} is outside the documented human range {lo:g}-{hi:g} (elbow and wrist, docs/hri.md)"
        )
    return v


@dataclass(frozen=True)
class JointArm:
    """A human arm holding the output, as an impedance about the joint's axis (the elbow or
    wrist on that axis): inertia, damping and stiffness to a fixed posture. On the twin it sits
    behind the load cell, as the hand of :func:`rdht.twin.bench.hand` does, reflected to the
    handle at the lever b (a mass J / b^2 on a spring K / b^2 and a damper B / b^2)."""

    stiffness_nm_per_rad: float
    damping_nms_per_rad: float
    inertia_kgm2: float
    name: str = "arm"

    def __post_init__(self):
        for nm in ("stiffness_nm_per_rad", "damping_nms_per_rad", "inertia_kgm2"):
            object.__setattr__(self, nm, check_documented(nm, getattr(self, nm)))

    def at_lever(self, lever_m: float) -> ArmImpedance:
        """The arm reflected to the handle at the lever ``lever_m`` (m): J / b^2, B / b^2, K / b^2."""
        b2 = _validate.positive("lever_m", lever_m) ** 2
        return ArmImpedance(
            self.name, self.inertia_kgm2 / b2, self.damping_nms_per_rad / b2, self.stiffness_nm_per_rad / b2
        )


def arm(stiffness_nm_per_rad: float, damping_nms_per_rad: float, inertia_kgm2: float) -> JointArm:
    """A human arm at the joint (Nm/rad, Nm s/rad, kg m^2), for ``Bench.run(arm(...), ...)``;
    values outside the documented human ranges (:data:`DOCUMENTED`) are refused."""
    return JointArm(
        stiffness_nm_per_rad,
        damping_nms_per_rad,
        inertia_kgm2,
        name=f"arm K={stiffness_nm_per_rad:g} Nm/rad, B={damping_nms_per_rad:g} Nm s/rad, J={inertia_kgm2:g} kg m^2",
    )
