"""Physical parameters of the IC DDR: the one place they live, each with its thesis source.

Two robots are built from them:

* :meth:`RigParams.design` (the default ``RigParams()``): exactly the design data (Table 3.1,
  Table 2.3, Table 3.3 and errata 4). Its lumped Θ is Table 3.3's.
* :meth:`RigParams.as_built`: the robot of chapter 5, whose identified Θ (Tables 5.3 and 5.4) has
  Θ1..Θ3 about twice Table 3.3's and Θ5 about 1.3 Θ4. It differs from the design by the physical
  causes listed in :data:`AS_BUILT_CAUSES`, each with its source or rationale, and it has what
  the master's five-parameter model lacks: winding inductance, Coulomb friction, and (in the firmware
  and the resolver) PWM and resolver quantisation and resolver noise.

:func:`true_theta` is the lumped Θ (Eq 2-64) that a robot's physics implies; Coulomb friction and
inductance are not part of Θ.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class ArmParams:
    """Rigid-body data of the positioning arm, Table 3.1 (SI units)."""

    J_r1: float = 1.37e-2  #: drive shaft assembly inertia, shoulder [kg m²] (Table 3.1)
    J_r2: float = 6.21e-3  #: drive shaft assembly inertia, elbow [kg m²] (Table 3.1)
    m1: float = 2.54  #: shoulder arm mass [kg] (Table 3.1)
    m2: float = 5.13  #: elbow arm mass [kg] (Table 3.1)
    I1: float = 0.131  #: shoulder arm inertia about frame 1 [kg m²] (Table 3.1)
    I2: float = 0.199  #: elbow arm inertia about frame 2 [kg m²] (Table 3.1)
    l1: float = 0.175  #: centre of mass, shoulder arm [m] (Table 3.1)
    l2: float = 0.131  #: centre of mass, elbow arm [m] (Table 3.1)
    L: float = 0.32  #: distance between joints (both links) [m] (Table 3.1)
    #: joint viscous friction [N m s/rad]: P4 = Θ4 Ch - bh, P5 = Θ5 Ch - bh with Θ4 = 877,
    #: Θ5 = 850 of Table 3.3 (errata 4; the thesis sets friction from a 5 % dissipation assumption)
    P4: float = 877 * (2.51 * 3.26e-3 / 2.7) - 2.51 * 2.513 / 2.7
    P5: float = 850 * (2.51 * 3.26e-3 / 2.7) - 2.51 * 2.513 / 2.7
    #: point mass at the tip (the origin of frame 2, a distance L beyond the elbow) [kg]; not in
    #: the design data, which lump the wrist into m2 (section 2.2); the robot carries up to 2 kg
    payload_kg: float = 0.0
    #: Coulomb (dry) friction torque of each joint's drive train [N m], smoothed as
    #: Tc tanh(Ȧ / w0) (see :attr:`coulomb_w0_rad_s`); not in Eq 2-53, not part of Θ
    Tc1: float = 0.0
    Tc2: float = 0.0
    #: velocity scale of the smoothed Coulomb friction [rad/s]: below it the friction acts as a
    #: steep viscous term (slope Tc / w0), which keeps the model free of stick-slip chatter
    coulomb_w0_rad_s: float = 0.005

    @property
    def P1(self) -> float:
        """I1 - 2 m1 l1 L + m1 L² + m2 L² [kg m²] (Eq 2-48)."""
        return (self.I1 - 2 * self.m1 * self.l1 * self.L + self.m1 * self.L**2 + self.m2 * self.L**2
                + self.payload_kg * self.L**2)

    @property
    def P2(self) -> float:
        """m2 L² - m2 l2 L [kg m²] (Eq 2-48); a tip payload adds mp L²."""
        return self.m2 * self.L**2 - self.m2 * self.l2 * self.L + self.payload_kg * self.L**2

    @property
    def P3(self) -> float:
        """I2 - 2 m2 l2 L + m2 L² [kg m²] (Eq 2-48); a tip payload adds mp L².

        I2 and l2 are taken about frame 2, at the tip (Paul's convention: P3 = I_c + m2 (L - l2)²),
        so a point mass at the tip adds mp L² to P1, P2 and P3 alike."""
        return self.I2 - 2 * self.m2 * self.l2 * self.L + self.m2 * self.L**2 + self.payload_kg * self.L**2


@dataclass(frozen=True)
class MotorParams:
    """INLAND RBE 03006-A50 brushless motor, Table 2.3, and its drive."""

    R: float = 2.7  #: terminal resistance [ohm] (Table 2.3)
    D: float = 1.4e-2  #: terminal inductance [H] (Table 2.3)
    Kt: float = 2.51  #: torque sensitivity [N m/A] (Table 2.3)
    Kb: float = 2.513  #: back EMF [V s/rad] (Table 2.3)
    poles: int = 12  #: number of poles (Table 2.3) -> 6 pole pairs (errata 5)
    supply_V: float = 100.0  #: PWM supply [V] (section 2.4.1: 100 V swing)
    #: amplifier constant Ka [V/count] as printed in Table 3.3 (100 V over the assumed input range
    #: 30720 is 3.255e-3; the printed, rounded 3.26e-3 is what reproduces Table 3.3's Θ)
    Ka: float = 3.26e-3
    #: resistance in series with each winding in the drive circuit (power-stage switches, current
    #: shunt, cabling) [ohm, terminal-equivalent like R]; the design data assume none
    R_series: float = 0.0

    @property
    def R_circuit(self) -> float:
        """Resistance of the whole motor circuit [ohm, terminal-equivalent]: R + R_series."""
        return self.R + self.R_series

    @property
    def pole_pairs(self) -> int:
        return self.poles // 2

    @property
    def Ch(self) -> float:
        """η = Kt Ka / R [N m/count] (Eq 2-62, 2-63; Table 3.3: 3.03e-3), R the circuit's."""
        return self.Kt * self.Ka / self.R_circuit

    @property
    def bh(self) -> float:
        """b = Kt Kb / R [N m s/rad] (Eq 2-62; errata 4: 2.336), R the circuit's."""
        return self.Kt * self.Kb / self.R_circuit

    # --- three-phase equivalent (see hil/plant/motor.py) -------------------------------------
    #: phase-voltage amplitude per demand count [V/count] set by the axis firmware: a demand of
    #: 32768 counts (11-bit amplitude 1024) is half the supply per phase (axis_fw/commutation.py)
    @property
    def kappa(self) -> float:
        return self.supply_V / 2 / 32768

    @property
    def phase_ratio(self) -> float:
        """κ / Ka: how the per-phase constants scale from the terminal ones."""
        return self.kappa / self.Ka

    @property
    def R_phase(self) -> float:
        """Per-phase circuit resistance [ohm] such that ideal commutation gives Eq 2-62 exactly."""
        return 1.5 * self.R_circuit * self.phase_ratio**2

    @property
    def L_phase(self) -> float:
        """Per-phase inductance [H]: the winding's D (Table 2.3) in per-phase units, so the electrical
        time constant is D / R_circuit (Table 2.4's D/R = 5.2 ms for the design)."""
        return self.D * (1.5 * self.R * self.phase_ratio**2) / self.R

    @property
    def k_t_phase(self) -> float:
        """Per-phase torque constant [N m/A]."""
        return self.Kt * self.phase_ratio

    @property
    def k_e_phase(self) -> float:
        """Per-phase back-EMF constant [V s/rad]."""
        return self.Kb * self.phase_ratio


@dataclass(frozen=True)
class RigParams:
    """Everything the emulated world needs; ``as_built`` variants differ from the design data."""

    arm: ArmParams = field(default_factory=ArmParams)
    motor: MotorParams = field(default_factory=MotorParams)
    #: hard stops [rad]: A1 (shoulder) and q2 = A2 - A1 (elbow relative to shoulder)
    stop_A1_rad: tuple[float, float] = (math.radians(-175), math.radians(175))
    stop_q2_rad: tuple[float, float] = (math.radians(-165), math.radians(165))
    stop_stiffness: float = 5.0e3  #: [N m/rad]
    stop_damping: float = 50.0  #: [N m s/rad]
    #: resolver: lowest bits unreliable (chapter 5: the lowest 3 of 16 bits)
    resolver_noise_bits: int = 3
    #: electrical alignment of each rotor relative to its resolver zero [rad electrical];
    #: what RotOffset commissioning must find
    rotor_alignment_rad: tuple[float, float] = (1.234, -2.345)
    inductance: bool = False  #: model the phase inductance (adds a 5 ms pole per motor)

    @classmethod
    def design(cls) -> RigParams:
        """The robot of the design data (Table 3.1, Table 2.3, Table 3.3; errata 4): ``RigParams()``."""
        return cls()

    @classmethod
    def as_built(cls) -> RigParams:
        """The robot of chapter 5: the design data changed by the causes of :data:`AS_BUILT_CAUSES`.

        Its :func:`true_theta` is near Table 5.4's ED row (the thesis's "best candidates", used for
        control in 5.3): Θ1..Θ3 about twice Table 3.3's, Θ5 about 1.3 Θ4. It has the winding
        inductance on, Coulomb friction in both joints, and the resolver noise of chapter 5."""
        return cls(
            arm=ArmParams(P4=AS_BUILT_P4, P5=AS_BUILT_P5, payload_kg=AS_BUILT_PAYLOAD_KG,
                          Tc1=AS_BUILT_TC1, Tc2=AS_BUILT_TC2),
            motor=MotorParams(R_series=AS_BUILT_R_SERIES),
            inductance=True,
        )


# --- the as-built robot (Tables 5.3, 5.4 and the text of section 5.2) ------------------------------
#: Series resistance of the drive circuit [ohm]: equal to the winding's R, so the circuit has 2 R,
#: and Ch = Kt Ka / (2 R) and bh = Kt Kb / (2 R) are both half the design's. Rationale: Θ1..Θ3 of
#: Tables 5.3/5.4 are about twice Table 3.3's (the thesis blames the input voltage gain, 5.2), but Θ4
#: is not: every identifier finds Θ4 = 822..947, about the design's 877. A lower amplifier gain Ka
#: would double Θ1..Θ3 and make Θ4 = P4/Ch + Kb/Ka >= 2 x 771 = 1542, which the tables rule out; a
#: resistance in the circuit halves Ch and bh together and leaves bh/Ch = Kb/Ka = 771, as the
#: tables need. The 2.7 ohm (bridge switches, shunt, cable and a warm winding) is an assumption
#: sized to the tables, not a measured value.
AS_BUILT_R_SERIES: float = 2.7
#: Payload at the tip [kg]: a gripper or tool not in the design data (which lump the wrist into m2);
#: sized so that Θ1 and Θ2 meet Table 5.4's ED row (432.3, 213.3) within 1 %.
AS_BUILT_PAYLOAD_KG: float = 0.15
#: Shoulder viscous friction [N m s/rad]: Table 5.4 (ED) Θ4 = 822.3 = (P4 + bh)/Ch with the halved
#: Ch and bh above. The design's 0.321 was itself an assumption (5 % dissipation, section 3.5).
AS_BUILT_P4: float = 0.078
#: Elbow viscous friction [N m s/rad]: the shoulder's plus 0.38 for the steel-band pulley drive,
#: so that Θ5 = 1.3 Θ4 (Table 5.4, ED: 1073.4); section 5.2: "joint 2 ... has longer drive train
#: than joint 1 due to the pulley mechanism and could have bigger frictional dissipation".
AS_BUILT_P5: float = 0.46
#: Coulomb friction [N m]: rolling bearings of the shoulder (about 0.05 N m, an estimate for two
#: large bearings; the thesis gives no figure), and twice that for the elbow's longer drive train
#: (its bearings, both pulleys and the steel band). About 1 % of the torque of a 6000-count demand.
AS_BUILT_TC1: float = 0.05
AS_BUILT_TC2: float = 0.10

#: The as-built causes, each as (name, what it changes, source or rationale), for reports.
AS_BUILT_CAUSES: tuple[tuple[str, str, str], ...] = (
    ("series resistance", f"R_series = {AS_BUILT_R_SERIES} ohm: Ch and bh halve, Θ1..Θ3 double",
     "Tables 5.3/5.4: Θ1..Θ3 about 2x Table 3.3, Θ4 not (rules out a lower Ka)"),
    ("tip payload", f"{AS_BUILT_PAYLOAD_KG} kg at the tip: P1, P2, P3 + mp L²",
     "Table 5.4 (ED) Θ1, Θ2"),
    ("shoulder friction", f"P4 = {AS_BUILT_P4} N m s/rad", "Table 5.4 (ED) Θ4"),
    ("belt-drive friction", f"P5 = {AS_BUILT_P5} N m s/rad", "Θ5 = 1.3 Θ4, Table 5.4 and text of 5.2"),
    ("Coulomb friction", f"Tc = {AS_BUILT_TC1}, {AS_BUILT_TC2} N m (smoothed, w0 = 0.005 rad/s)",
     "bearing estimate; not part of Θ"),
    ("winding inductance", "D = 14 mH per winding (Table 2.3); D / (2 R) = 2.6 ms",
     "Table 2.3, 2.4; neglected by Eq 2-62"),
)


def lumped_theta(p: RigParams) -> tuple[float, float, float, float, float]:
    """Θ1..Θ5 of Eq 2-64 implied by physical parameters (errata 4).

    Θ1 = (P1 + Jr1)/Ch, Θ2 = P2/Ch, Θ3 = (P3 + Jr2)/Ch, Θ4 = (P4 + bh)/Ch, Θ5 = (P5 + bh)/Ch, with
    the payload in P1..P3 and the series resistance in Ch and bh."""
    a, mo = p.arm, p.motor
    Ch = mo.Ch
    return (
        (a.P1 + a.J_r1) / Ch,
        a.P2 / Ch,
        (a.P3 + a.J_r2) / Ch,
        (a.P4 + mo.bh) / Ch,
        (a.P5 + mo.bh) / Ch,
    )


def true_theta(p: RigParams) -> tuple[float, float, float, float, float]:
    """The lumped Θ1..Θ5 (Eq 2-64) that the robot's physics implies: :func:`lumped_theta`.

    It is what an identifier should find from noise-free data of a static-motor robot. Coulomb
    friction, inductance and the hard stops are outside Eq 2-65 and so outside Θ."""
    return lumped_theta(p)


#: The robots by name (``hil run --robot``, the pytest plugin's ``--icddr-robot``).
ROBOTS: dict[str, Callable[[], RigParams]] = {"as-built": RigParams.as_built, "design": RigParams.design}
