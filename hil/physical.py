"""Physical parameters of the IC DDR: the one place they live, each with its thesis source.

Everything the plant needs is derived from these (Table 3.1, Table 2.3, Table 3.3 and errata 4).
"""

from __future__ import annotations

import math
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

    @property
    def P1(self) -> float:
        """I1 - 2 m1 l1 L + m1 L² + m2 L² [kg m²] (Eq 2-48)."""
        return self.I1 - 2 * self.m1 * self.l1 * self.L + self.m1 * self.L**2 + self.m2 * self.L**2

    @property
    def P2(self) -> float:
        """m2 L² - m2 l2 L [kg m²] (Eq 2-48)."""
        return self.m2 * self.L**2 - self.m2 * self.l2 * self.L

    @property
    def P3(self) -> float:
        """I2 - 2 m2 l2 L + m2 L² [kg m²] (Eq 2-48)."""
        return self.I2 - 2 * self.m2 * self.l2 * self.L + self.m2 * self.L**2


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

    @property
    def pole_pairs(self) -> int:
        return self.poles // 2

    @property
    def Ch(self) -> float:
        """η = Kt Ka / R [N m/count] (Eq 2-62, 2-63; Table 3.3: 3.03e-3)."""
        return self.Kt * self.Ka / self.R

    @property
    def bh(self) -> float:
        """b = Kt Kb / R [N m s/rad] (Eq 2-62; errata 4: 2.336)."""
        return self.Kt * self.Kb / self.R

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
        """Per-phase resistance [ohm] such that ideal commutation gives Eq 2-62 exactly."""
        return 1.5 * self.R * self.phase_ratio**2

    @property
    def L_phase(self) -> float:
        """Per-phase inductance [H], keeping the electrical time constant D/R of Table 2.4."""
        return self.D * self.R_phase / self.R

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


def lumped_theta(p: RigParams) -> tuple[float, float, float, float, float]:
    """Θ1..Θ5 of Eq 2-64 implied by physical parameters (errata 4)."""
    a, mo = p.arm, p.motor
    Ch = mo.Ch
    return (
        (a.P1 + a.J_r1) / Ch,
        a.P2 / Ch,
        (a.P3 + a.J_r2) / Ch,
        (a.P4 + mo.bh) / Ch,
        (a.P5 + mo.bh) / Ch,
    )
