"""Physical parameters of the digital twin of the paper's test bench, in SI units.

Each value says where it comes from: [paper]/[datasheet] (the paper's sec. II-B and the parts
it names), [geometry] (computed from those), [assumed] (a typical value for such a part, not
given in the paper), [calibrated] (fitted once, by ``python -m rdht.twin.calibrate``, so that
the twin's clamped chirp identified by the paper's criterion gives Table I; only the hose
length changes between the three rows) or [calibrated to fig. N] (chosen inside the range its
comment states so that what the paper's fig. N shows comes out: fig. 7's |P_o| with a
compliant hand, fig. 8's backdrive bounds). :data:`RANGES` gives every
parameter's physical range and its source; a twin file (:mod:`rdht.twin.twinfile`) and
``rdht twin calibrate`` stay inside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from rdht import _validate
from rdht._validate import InputError
from rdht.model.constants import (
    EFFECTIVE_AREA_M2,
    HOSE_INNER_DIAMETER_M,
    LOAD_CELL_CAPACITY_N,
    LOAD_CELL_LEVER_M,
    MOTOR_PEAK_TORQUE_NM,
    PRESSURE_SENSOR_ACCURACY_PA,
    PRESSURE_SENSOR_RANGE_PA,
    PULLEY_RADIUS_M,
    SAMPLE_PERIOD_S,
)


def _positive_fields(obj, names):
    for n in names:
        _validate.positive(n, getattr(obj, n))


def _non_negative_fields(obj, names):
    for n in names:
        _validate.non_negative(n, getattr(obj, n))


@dataclass(frozen=True)
class MotorParams:
    """Direct-drive motor, its drive and the cogging compensation (paper fig. 2)."""

    rotor_inertia_kg_m2: float = 6.2e-4  # [datasheet] AKM52 rotor, ~6.2 kg cm^2
    pulley_inertia_kg_m2: float = 2.0e-5  # [geometry] aluminium toothed pulley, r = 23.9 mm
    torque_limit_nm: float = MOTOR_PEAK_TORQUE_NM  # [paper] peak torque 19.6 Nm
    current_loop_time_constant_s: float = 0.2e-3  # [assumed] drive current loop, ~800 Hz
    cogging_amplitude_nm: float = 0.06  # [assumed] ~0.7 % of rated torque
    cogging_periods_per_rev: float = 30.0  # [assumed]
    cogging_compensation_gain: float = 0.85  # [assumed] look-up table removes 85 % ...
    cogging_compensation_phase_rad: float = 0.05  # [assumed] ... with a small phase error
    coulomb_friction_nm: float = 0.12  # [assumed] bearings, seals (before the sensor)
    viscous_friction_nm_s_rad: float = 0.004  # [assumed]
    # Dahl break-away displacement of all friction before the sensor (input side) [assumed]:
    # the input diaphragms' rolling hysteresis over ~1 mm of piston stroke (r theta). The
    # paper's clamped families are linear (fig. 3) although the rotor moves ~3 mrad at 0.75 Nm:
    # the pre-sliding range must be far larger than that.
    friction_break_away_rad: float = 0.05

    def __post_init__(self):
        _positive_fields(
            self,
            [
                "rotor_inertia_kg_m2",
                "torque_limit_nm",
                "current_loop_time_constant_s",
                "cogging_periods_per_rev",
                "friction_break_away_rad",
            ],
        )
        _non_negative_fields(
            self, ["pulley_inertia_kg_m2", "cogging_amplitude_nm", "coulomb_friction_nm", "viscous_friction_nm_s_rad"]
        )


@dataclass(frozen=True)
class TransmissionParams:
    """Rolling-diaphragm cylinders, belts, hoses and fluid (per side unless stated)."""

    effective_area_m2: float = EFFECTIVE_AREA_M2  # [paper] mean-diameter rule, 510.7 mm^2
    pulley_radius_m: float = PULLEY_RADIUS_M  # [paper] 23.9 mm
    hose_length_m: float = 1.5  # [paper] 1.0 / 1.5 / 2.0 m tested; any value
    hose_inner_diameter_m: float = HOSE_INNER_DIAMETER_M  # [paper] 6 mm
    fluid_density_kg_m3: float = 998.0  # [datasheet] water, 20 C
    fluid_viscosity_pa_s: float = 1.0e-3  # [datasheet] water, 20 C
    # segments of the distributed line: line_segments_per_metre times the length, at least
    # line_segments_min. Per metre, so that a long line's segment frequency (and the
    # integration step it needs) does not depend on its length: 7 per metre lets the leapfrog
    # run at four substeps per sample. At least 10, because the hose wall's relaxation states,
    # one per pair of interior nodes, resolve the line's own first mode by the segment count
    # alone: its error halves from 8 to 12 segments whatever the length (1.2 %, 0.9 %, 0.7 %
    # from n to 2n), and 10 is the least that keeps the four lowest modes within 1 % of the
    # doubled line (tests/twin/test_twin.py checks n against 2n at every length the tests
    # use). Shorter hoses than 10 / 7 m then have shorter, stiffer segments and more substeps
    # (physics.pack): 6 at 1 m
    line_segments_per_metre: float = 7.0
    line_segments_min: int = 10
    # effective bulk modulus of fluid + entrained air + Kevlar-braided hose wall; sets the
    # hose's compliance per metre and its wave speed sqrt(B / rho) [calibrated]
    effective_bulk_modulus_pa: float = 2.45567e8
    # oscillatory-flow friction factor on the Poiseuille resistance (Womersley number ~40 at
    # the resonance, plus fittings) [calibrated]: refitted, with the hose wall below, for Table
    # I's damping alone (the least-squares fit of the three rows' zeta errors over this factor,
    # the other calibrated parameters kept), in turn with the input side's friction for fig. 8
    # until neither moves (studies/second_resonance.py, frictions_for_wall). Without the wall's
    # loss the same fit gives 18.33 (studies/elastic_wall_twin.json)
    hose_friction_factor: float = 11.1653
    # cylinder + belt + diaphragm at each end, per side [calibrated with the measured static
    # stiffness, 230 Nm/rad, as a target]. The two ends use the same parts (paper sec. II-A),
    # yet Table I's frequencies scale as 1/sqrt(L) (fixed compliance, fluid mass ~ L), not 1/L
    # (compliance in the hose), and 230 Nm/rad with ~32 Hz needs most of the compliance
    # between the light rotor and the heavy fluid column: the calibration puts the input end
    # at about a third of the output end's stiffness (entrained air at the motor side,
    # longer input belt: not separable from the paper's data).
    output_side_stiffness_n_m: float = 8.67135e5
    input_side_stiffness_n_m: float = 3.17336e5
    output_side_loss_s: float = 8.36416e-4  # [calibrated] Kelvin-Voigt loss time of the output side
    input_side_loss_s: float = 8.36416e-4  # [calibrated, tied to the output side: the same parts]
    # viscoelastic loss of the hose wall, a standard linear solid [assumed, inside a sourced
    # range]. A braided hose's wall is lossy, and its dynamic bulk modulus is "significantly and
    # consistently higher" than its static one (Johnston, Way, Drew & Longmore, J. Vib. Acoust.
    # 132(2) 021011, 2010; Yu & Kojima, J. Acoust. Soc. Am. 104(6), 1998), with the loss factors
    # of elastomers (0.1-1). hose_wall_loss_s is beta, the loss time at low frequencies (a
    # Kelvin-Voigt wall's loss factor w beta, on the line's compliance); hose_wall_relaxation_s
    # is tau: 0 makes the wall Kelvin-Voigt, > 0 a standard linear solid whose stiffness rises
    # from the static one at low frequencies to (1 + beta / tau) times it at high ones, with the
    # loss factor (beta / tau) w tau / (1 + (1 + beta / tau) (w tau)^2), largest,
    # (beta / tau) / (2 sqrt(1 + beta / tau)), at 1 / (2 pi tau sqrt(1 + beta / tau)). 1.3 ms /
    # 1.3 ms: the high-frequency stiffness twice the static one, the loss factor 0.23 at the
    # first resonance (33 Hz at 150 cm), 0.35 at the link's mode (96 Hz, near the largest, at
    # 87 Hz), inside elastomers' 0.1-1. The effective bulk modulus above stays the static one
    # (Table I's frequencies and the 230 Nm/rad). A Kelvin-Voigt wall's loss is updated
    # explicitly and needs substeps in proportion to beta; a standard linear solid's relaxation
    # is exact and needs none beyond the line's own up to beta / tau = 1
    # (physics._wall_substeps). What the wall does to the comparisons, the certificate and the
    # run time, against the wall without loss (studies/elastic_wall_twin.json):
    # studies/second_resonance.py and the README's "Results it reproduces"
    hose_wall_loss_s: float = 1.3e-3
    hose_wall_relaxation_s: float = 1.3e-3
    preload_pa: float = 6.0e5  # [assumed] static pressure of both lines
    # Coulomb friction of each side's diaphragms, cylinders and belt [calibrated to fig. 8], within the
    # range of rolling diaphragms: a diaphragm's rolling hysteresis is ~0.1-1 % of its force
    # (6 bar x 510.7 mm^2 = 306 N per chamber, two chambers per side: 0.6-6 N at r = 23.9 mm,
    # 0.015-0.15 Nm per side; diaphragm makers' data), the belts and pulley bearings add to it.
    # Fig. 8 sets the split: the open-loop bound (~0.6 Nm at 0.25 Hz) feels all friction, the
    # closed-loop bound (~0.2 Nm) only what acts after the pressure sensors (output side,
    # bearings) plus the loop's own error; the input side also carries the longer input belt.
    # The input side's, before the sensor (range 0.015-0.3 Nm, see above), is the value at which
    # the open-loop bound at 0.25 Hz is the paper's 0.6 Nm (studies/backdrive_friction.py); the
    # open loop also feels the hose's flow resistance, so it moves with the hose friction factor
    # (0.129 for the wall without loss, whose friction factor is higher:
    # studies/elastic_wall_twin.json)
    input_coulomb_friction_nm: float = 0.184
    output_coulomb_friction_nm: float = 0.05  # after the sensor, no load (range 0.015-0.15 Nm, see above)
    # growth of the output side's Coulomb level per Nm transmitted [assumed, from sources]:
    # timing-belt drives are quoted 94-98 % efficient (belt makers' design manuals), i.e. 2-6 %
    # of the transmitted torque is lost in tooth meshing and belt flexing; cylinder friction
    # grows with the chamber pressure (Tran & Yanada, Intell. Control Autom. 4(2), 2013: the
    # hysteresis loop grows with driving pressure). In an antagonistic pair with a common
    # preload the two chambers' pressures move oppositely, so a friction linear in each
    # chamber's pressure cancels; what is left grows with the pressure difference, i.e. with
    # the transmitted torque: 2 % of |T_p|.
    output_friction_per_nm: float = 0.02
    output_viscous_friction_nm_s_rad: float = 0.02  # [assumed]
    # Dahl break-away of the output side [calibrated to fig. 7], range 1-5 mrad (24-120 um of
    # belt and piston travel at r = 23.9 mm): pre-sliding displacements of lubricated and
    # elastomer contacts are micrometres to a few hundred micrometres (Armstrong-Helouvry,
    # Dupont & Canudas de Wit, Automatica 30(7), 1994). Fig. 7 is its only witness: a hand
    # lets the link move ~1 deg against it, and the paper finds |P_o| below 1 for the
    # compliant postures from this friction. The clamped tests barely move the output (3 mrad
    # at 15 Nm on the load cell), so fig. 3 cannot see it; the static test's pressure-torque
    # error grows with it (the friction after the sensors then reaches its Coulomb level), and
    # the exact Dahl update keeps that test converged at any break-away (the physics tests
    # check it against 4x the substeps)
    output_friction_break_away_rad: float = 0.003
    # explicit delay of the command path: constant software/sampling part, plus a part growing
    # with hose length that the line does not produce [calibrated]
    delay_constant_s: float = 2.00227e-3
    delay_per_metre_s_m: float = 0.844573e-3

    def __post_init__(self):
        _positive_fields(
            self,
            [
                "effective_area_m2",
                "pulley_radius_m",
                "hose_length_m",
                "hose_inner_diameter_m",
                "output_friction_break_away_rad",
                "fluid_density_kg_m3",
                "fluid_viscosity_pa_s",
                "effective_bulk_modulus_pa",
                "input_side_stiffness_n_m",
                "output_side_stiffness_n_m",
            ],
        )
        _non_negative_fields(
            self,
            [
                "hose_friction_factor",
                "output_side_loss_s",
                "input_side_loss_s",
                "hose_wall_loss_s",
                "hose_wall_relaxation_s",
                "preload_pa",
                "input_coulomb_friction_nm",
                "output_coulomb_friction_nm",
                "output_friction_per_nm",
                "output_viscous_friction_nm_s_rad",
                "delay_constant_s",
                "delay_per_metre_s_m",
            ],
        )
        _validate.positive("line_segments_per_metre", self.line_segments_per_metre)
        n_min = self.line_segments_min
        if isinstance(n_min, bool) or not isinstance(n_min, int) or n_min < 2:
            raise InputError(f"line_segments_min must be an integer >= 2, got {self.line_segments_min!r}")

    # -- derived (geometry) --------------------------------------------------------------------
    @property
    def line_segments(self) -> int:
        """Segments of the line model of one hose: ``line_segments_per_metre`` times its
        length, at least ``line_segments_min``."""
        return max(self.line_segments_min, round(self.line_segments_per_metre * self.hose_length_m))

    @property
    def hose_area_m2(self) -> float:
        """The hose's inner cross-section, m^2."""
        return math.pi / 4.0 * self.hose_inner_diameter_m**2

    @property
    def torque_per_pa_m3(self) -> float:
        """A_e r of equation (1)."""
        return self.effective_area_m2 * self.pulley_radius_m

    @property
    def hose_inertance_kg_m4(self) -> float:
        """The fluid column's inertance rho L / A_h, kg/m^4 (pressure per volume acceleration)."""
        return self.fluid_density_kg_m3 * self.hose_length_m / self.hose_area_m2

    @property
    def hose_resistance_pa_s_m3(self) -> float:
        """The hose's flow resistance: Poiseuille's 128 mu L / (pi d^4) times the friction factor, Pa s/m^3."""
        d = self.hose_inner_diameter_m
        return self.hose_friction_factor * 128.0 * self.fluid_viscosity_pa_s * self.hose_length_m / (math.pi * d**4)

    @property
    def hose_compliance_m3_pa(self) -> float:
        """The hose's volume compliance A_h L / B, m^3/Pa."""
        return self.hose_area_m2 * self.hose_length_m / self.effective_bulk_modulus_pa

    @property
    def wave_speed_m_s(self) -> float:
        """Speed of pressure waves along the hose, sqrt(B / rho)."""
        return math.sqrt(self.effective_bulk_modulus_pa / self.fluid_density_kg_m3)

    @property
    def input_side_compliance_m3_pa(self) -> float:
        """The input end's volume compliance A_e^2 / k, m^3/Pa (its stiffness seen as a chamber)."""
        return self.effective_area_m2**2 / self.input_side_stiffness_n_m

    @property
    def output_side_compliance_m3_pa(self) -> float:
        """The output end's volume compliance A_e^2 / k, m^3/Pa (its stiffness seen as a chamber)."""
        return self.effective_area_m2**2 / self.output_side_stiffness_n_m

    @property
    def fluid_inertia_kg_m2(self) -> float:
        """Both hoses' fluid reflected to a pulley: 2 rho L (A_e r)^2 / A_h (all of it; a
        distributed line's first mode carries only part of it)."""
        return 2.0 * self.hose_inertance_kg_m4 * self.torque_per_pa_m3**2

    @property
    def static_stiffness_nm_per_rad(self) -> float:
        """Motor shaft to output shaft, both sides' compliances in series with the pistons:
        2 (A_e r)^2 / (C_in + C_hose + C_out)."""
        c = self.input_side_compliance_m3_pa + self.hose_compliance_m3_pa + self.output_side_compliance_m3_pa
        return 2.0 * self.torque_per_pa_m3**2 / c

    def hose_wall_loss_factor(self, freq_hz: float) -> float:
        """The hose wall's loss factor (imaginary over real part of its stiffness) at
        ``freq_hz`` (Hz): w beta for a Kelvin-Voigt wall (``hose_wall_relaxation_s`` = 0), and
        r w tau / (1 + (1 + r) (w tau)^2) with r = beta / tau for a standard linear solid, whose
        stiffness is the static one times 1 + r j w tau / (1 + j w tau)."""
        w, beta, tau = 2.0 * math.pi * freq_hz, self.hose_wall_loss_s, self.hose_wall_relaxation_s
        if tau == 0.0:
            return w * beta
        r, x = beta / tau, w * tau
        return r * x / (1.0 + (1.0 + r) * x * x)

    @property
    def command_delay_s(self) -> float:
        """The explicit delay of the command path for this hose length, s."""
        return self.delay_constant_s + self.delay_per_metre_s_m * self.hose_length_m


@dataclass(frozen=True)
class OutputParams:
    """Output pulley, link and load cell."""

    # [geometry] what moves before the load cell's gauges: the output pulley (~2e-5), a light
    # 390 mm aluminium link (0.1-0.2 kg: m L^2 / 3 = 0.005-0.010) and the link-side half of the
    # single-point load cell at its end (0.03-0.05 kg at 0.39 m: 0.0046-0.0076); 0.0097-0.018
    # kg m^2. On the load cell's spring this inertia is the mode fig. 3 shows above 80 Hz in P_o;
    # at this value it sits at 96 Hz and shows in P_p too (the paper: "hardly"; the paper gives
    # no mass for its link; the hose wall's loss keeps it within "hardly"). The range's light
    # part (0.012) would move it to 108 Hz, above the 0-100 Hz chirps (and the 1-100 Hz FRF rdht
    # identify stores) that the robust certificate (rdht.control.robust) reads: above its FRF
    # the certificate assumes the error at the FRF's top, 3.8 with the mode at 96 Hz but 1 with
    # it at 108 Hz, while the line's modes above 100 Hz make the twin's true error 5-12 there,
    # so it would certify 125 Hz against the twin's 75 Hz onset; a chirp to 200 Hz certifies
    # 44-46 Hz with either link (studies/second_resonance.py). Fig. 8's +/-0.2 Nm at 1 Hz
    # (+/-20 deg: 13.8 rad/s^2) would need <= 0.005, below the geometric range.
    link_inertia_kg_m2: float = 0.015
    handle_mass_kg: float = 0.1  # [assumed] handle behind the load cell (not in the clamped test)
    lever_m: float = LOAD_CELL_LEVER_M  # [paper] b = 390 mm
    load_cell_stiffness_n_m: float = 3.0e4  # [assumed] 3 kg single-point cell, ~1 mm at capacity
    # [assumed, inside a sourced range] the damping of the link's own mode (its inertia on the
    # load cell's spring, both at the lever: zeta = c b / (2 sqrt(k J))) comes from the bolted
    # joints of pulley, link, load cell and handle (an aluminium cell's material damping is far
    # lower). Structural damping ratios: steel elements 1-4 % (Eurocode 8 part 6, ENV 1998-6
    # annex B), bolted steel structures at working stress 5-7 % (Newmark & Hall, Earthquake
    # spectra and design, EERI 1982), bolted steel bridges 0.5-0.8 % (EN 1991-1-4 annex F:
    # logarithmic decrements 0.03-0.05): 0.5-7 %, i.e. 0.54-7.6 N s/m at this link. 3.0 N s/m is
    # 2.8 %: the lower half, for a small assembly vibrating at micrometres (joint damping grows
    # with the slip amplitude). More would lower fig. 3's P_p in 80-100 Hz further, which the
    # hose wall's loss already keeps within the paper's "hardly visible"; at 4 % or 5 % the
    # robust certificate from the 0-100 Hz chirp stays below the twin's onset
    # (studies/second_resonance.py)
    load_cell_damping_n_s_m: float = 3.0
    bearing_coulomb_friction_nm: float = 0.03  # [assumed] output bearings (after the sensor)

    def __post_init__(self):
        _positive_fields(self, ["link_inertia_kg_m2", "lever_m", "load_cell_stiffness_n_m", "handle_mass_kg"])
        _non_negative_fields(self, ["load_cell_damping_n_s_m", "bearing_coulomb_friction_nm"])

    @property
    def link_mode_damping_ratio(self) -> float:
        """Damping ratio of the link's own mode: its inertia on the load cell's spring and damper,
        both at the lever, c b^2 / (2 sqrt(k b^2 J)) = c b / (2 sqrt(k J)); what the structural
        damping ratios of bolted assemblies bound."""
        return (
            self.load_cell_damping_n_s_m
            * self.lever_m
            / (2.0 * math.sqrt(self.load_cell_stiffness_n_m * self.link_inertia_kg_m2))
        )


@dataclass(frozen=True)
class SensorParams:
    """Sensors, all sampled at 1 kHz."""

    pressure_range_pa: float = PRESSURE_SENSOR_RANGE_PA  # [paper] Gems 3100, 16 bar
    pressure_noise_pa: float = 0.25 * PRESSURE_SENSOR_ACCURACY_PA  # [assumed] 0.01 bar RMS (0.06 % FS)
    pressure_offset_pa: float = 0.5 * PRESSURE_SENSOR_ACCURACY_PA  # [assumed] max static offset, per sensor
    pressure_gain_error: float = 1.5e-3  # [assumed] max gain error, per sensor
    pressure_bits: int = 16  # [assumed] ADC over the range
    load_cell_capacity_n: float = LOAD_CELL_CAPACITY_N  # [paper] 3 kg
    load_cell_noise_n: float = 0.015  # [assumed] 0.05 % of capacity
    load_cell_bits: int = 16
    encoder_bits: int = 20  # [assumed] motor encoder counts per revolution

    def __post_init__(self):
        _positive_fields(self, ["pressure_range_pa", "load_cell_capacity_n"])
        _non_negative_fields(
            self, ["pressure_noise_pa", "pressure_offset_pa", "pressure_gain_error", "load_cell_noise_n"]
        )


@dataclass(frozen=True)
class TwinParams:
    """Everything the twin needs: the bench with one hose length."""

    motor: MotorParams = field(default_factory=MotorParams)
    transmission: TransmissionParams = field(default_factory=TransmissionParams)
    output: OutputParams = field(default_factory=OutputParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    sample_period_s: float = SAMPLE_PERIOD_S
    # internal integration steps per sample (250 us; the leapfrog scheme is converged there:
    # tests/twin/test_integration.py checks Table I's fit against 4x the substeps); raised
    # automatically for short hoses, whose line segments are stiffer (see physics.pack)
    substeps: int = 4

    def __post_init__(self):
        _validate.positive("sample_period_s", self.sample_period_s)
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise InputError(f"substeps must be an integer >= 1, got {self.substeps!r}")

    def with_hose(self, hose_length_m: float) -> TwinParams:
        """The same bench with a hose of ``hose_length_m`` (m)."""
        return replace(self, transmission=replace(self.transmission, hose_length_m=float(hose_length_m)))

    @property
    def motor_side_inertia_kg_m2(self) -> float:
        """Rotor and pulley: what the motor's torque accelerates before the input belt, kg m^2."""
        return self.motor.rotor_inertia_kg_m2 + self.motor.pulley_inertia_kg_m2


def paper_bench(hose_length_m: float = 1.5) -> TwinParams:
    """The paper's bench with a hose of ``hose_length_m`` (any length, m)."""
    _validate.positive("hose_length_m", hose_length_m)
    return TwinParams().with_hose(hose_length_m)


# --- physical ranges ------------------------------------------------------------------------------
# The values a twin file (twin.json) or a calibration may give each parameter: outside them the
# part would not be the kind of part the twin models. Each range says where it comes from.
# "group.field" -> (lowest, highest, source).
RANGES: dict[str, tuple[float, float, str]] = {
    "motor.rotor_inertia_kg_m2": (1e-5, 1e-2, "servo motors of 0.1-30 Nm peak (AKM, Kollmorgen catalogue)"),
    "motor.pulley_inertia_kg_m2": (0.0, 1e-3, "aluminium/steel pulleys of radius <= 50 mm"),
    "motor.torque_limit_nm": (0.1, 200.0, "direct-drive servo motors' peak torques"),
    "motor.current_loop_time_constant_s": (2e-5, 5e-3, "servo drives' current-loop bandwidths 30 Hz-8 kHz"),
    "motor.cogging_amplitude_nm": (0.0, 2.0, "cogging of 0-10 % of rated torque, servo datasheets"),
    "motor.cogging_periods_per_rev": (1.0, 500.0, "slot/pole counts of servo motors"),
    "motor.cogging_compensation_gain": (0.0, 1.2, "a look-up table removes 0-100 % (120 %: overcompensation)"),
    "motor.cogging_compensation_phase_rad": (-math.pi, math.pi, "any phase error"),
    "motor.coulomb_friction_nm": (0.0, 2.0, "bearing and seal friction of servo motors, 0-10 % of peak"),
    "motor.viscous_friction_nm_s_rad": (0.0, 0.5, "bearing drag of servo motors"),
    "motor.friction_break_away_rad": (1e-5, 1.0, "Dahl pre-sliding: 0.2 um-24 mm of stroke at r = 23.9 mm"),
    "transmission.effective_area_m2": (1e-5, 1e-2, "rolling-diaphragm cylinders of 4-110 mm bore"),
    "transmission.pulley_radius_m": (5e-3, 0.2, "timing-belt pulleys"),
    "transmission.hose_length_m": (0.1, 20.0, "10-2000 cm: the line model's validity and run time"),
    "transmission.hose_inner_diameter_m": (1e-3, 0.05, "hydraulic hoses of 1-50 mm bore"),
    "transmission.fluid_density_kg_m3": (500.0, 2000.0, "water, oils, glycols"),
    "transmission.fluid_viscosity_pa_s": (1e-4, 1.0, "water (1e-3) to heavy oils"),
    "transmission.line_segments_per_metre": (2.0, 64.0, "line discretisation (convergence, run time)"),
    "transmission.line_segments_min": (2, 64, "line discretisation (convergence, run time)"),
    # the upper bound is pure water (2.2 GPa); braided hose walls and entrained air only lower it
    "transmission.effective_bulk_modulus_pa": (1e7, 2.3e9, "water's 2.2 GPa; air and hose walls lower it"),
    "transmission.hose_friction_factor": (1.0, 100.0, "oscillatory flow over Poiseuille, Womersley 1-100"),
    "transmission.output_side_stiffness_n_m": (1e4, 1e8, "cylinder + belt + diaphragm, 10 N/mm-100 kN/mm"),
    "transmission.input_side_stiffness_n_m": (1e4, 1e8, "cylinder + belt + diaphragm, 10 N/mm-100 kN/mm"),
    "transmission.output_side_loss_s": (0.0, 1e-2, "Kelvin-Voigt loss times of elastomers and belts"),
    "transmission.input_side_loss_s": (0.0, 1e-2, "Kelvin-Voigt loss times of elastomers and belts"),
    "transmission.hose_wall_loss_s": (0.0, 1e-2, "viscoelastic hose walls"),
    "transmission.hose_wall_relaxation_s": (
        0.0,
        1e-2,
        "viscoelastic hose walls: relaxation at 16 Hz-kHz, dynamic over static modulus (Johnston et al. 2010)",
    ),
    "transmission.preload_pa": (0.0, 4e6, "rolling diaphragms' rated pressures, <= 40 bar"),
    "transmission.input_coulomb_friction_nm": (0.0, 2.0, "diaphragm hysteresis and seals, 0-10 % of peak"),
    "transmission.output_coulomb_friction_nm": (0.0, 2.0, "diaphragm hysteresis and seals, 0-10 % of peak"),
    "transmission.output_friction_per_nm": (0.0, 0.1, "timing-belt drives 90-98 % efficient (makers' manuals)"),
    "transmission.output_viscous_friction_nm_s_rad": (0.0, 0.5, "belt and seal drag"),
    "transmission.output_friction_break_away_rad": (1e-5, 1.0, "Dahl pre-sliding, as on the input side"),
    "transmission.delay_constant_s": (0.0, 0.02, "sampling, drive and bus delays of 1 kHz loops"),
    "transmission.delay_per_metre_s_m": (0.0, 5e-3, "what the line model leaves of the hose's transit"),
    "output.link_inertia_kg_m2": (1e-4, 1.0, "links of 0.05-2 kg at 0.1-1 m"),
    "output.handle_mass_kg": (1e-3, 10.0, "handles and end effectors"),
    "output.lever_m": (0.01, 2.0, "load-cell levers"),
    "output.load_cell_stiffness_n_m": (1e3, 1e8, "single-point and S-beam cells, 0.01-1 mm at capacity"),
    "output.load_cell_damping_n_s_m": (
        0.0,
        1e3,
        "bolted links on load cells, 0.5-7 % of critical (Eurocode 8-6, Newmark & Hall): 2 zeta sqrt(k J) / b",
    ),
    "output.bearing_coulomb_friction_nm": (0.0, 1.0, "output bearings"),
    "sensors.pressure_range_pa": (1e5, 1e8, "pressure transducers of 1-1000 bar"),
    "sensors.pressure_noise_pa": (0.0, 1e5, "up to 1 bar RMS"),
    "sensors.pressure_offset_pa": (0.0, 1e5, "up to 1 bar"),
    "sensors.pressure_gain_error": (0.0, 0.1, "up to 10 %"),
    "sensors.pressure_bits": (8, 32, "ADC resolutions"),
    "sensors.load_cell_capacity_n": (1.0, 1e5, "load cells of 0.1 kg-10 t"),
    "sensors.load_cell_noise_n": (0.0, 100.0, "up to 100 N RMS"),
    "sensors.load_cell_bits": (8, 32, "ADC resolutions"),
    "sensors.encoder_bits": (8, 32, "encoder counts per revolution 2^8-2^32"),
    "sample_period_s": (1e-4, 0.1, "control loops of 10 Hz-10 kHz"),
    "substeps": (1, 200, "integration substeps per sample"),
}
