"""Timing contract shared by master and firmware (thesis 5.1.2).

The MSRC (mark space ratio counter) counts at 6.144 MHz and overflows every 256 counts, so its
interrupt runs at 24 kHz. That interrupt is the axis controller's only clock: one *tick* is one
MSRC interrupt (one 41.67 us time slice); sixteen slices make one task-table *cycle* (1.5 kHz).
"""

from __future__ import annotations

#: MSRC counting clock [Hz] (thesis 5.1.2).
MSRC_COUNT_HZ: int = 6_144_000
#: MSRC counts per PWM period (8-bit counter).
MSRC_COUNTS_PER_PERIOD: int = 256
#: MSRC interrupt rate = PWM rate [Hz]: 6.144 MHz / 256 = 24 kHz.
TICK_HZ: int = MSRC_COUNT_HZ // MSRC_COUNTS_PER_PERIOD
#: One tick [s] (41.67 us).
TICK_S: float = 1.0 / TICK_HZ
#: Time slices per task-table cycle.
SLICES_PER_CYCLE: int = 16
#: Task-table cycle rate [Hz] (1.5 kHz: the rate of the axis-local IJ controller).
CYCLE_HZ: int = TICK_HZ // SLICES_PER_CYCLE

#: Nominal bit rate of the bus [bit/s].
BITRATE: int = 1_000_000

#: Default master cycle (SYNC) period [us]; chapter 5 runs FDC at 100 Hz.
DEFAULT_SYNC_PERIOD_US: int = 10_000
#: Default heartbeat producer period of every node [ms] (CiA 301 object 0x1017).
DEFAULT_HEARTBEAT_MS: int = 100
#: Default master-heartbeat consumer timeout in the axes [ms] (CiA 301 object 0x1016).
DEFAULT_HEARTBEAT_TIMEOUT_MS: int = 500
#: The master waits this long after SYNC for the FEEDBACKs, then sends its DEMANDs [us]: the axes
#: answer within 10 slices (0.42 ms) plus the receive latency; 1 ms leaves room for bus load.
FEEDBACK_WINDOW_US: int = 1_000
#: The master's SDO client gives up on one frame exchange after this long [s] (and sends abort
#: 0x05040000); the node answers within one 16-slice cycle (0.67 ms) plus the receive latency.
SDO_TIMEOUT_S: float = 0.1
#: After NMT RESET_COMM every axis must send its boot-up message within this long [s].
DISCOVERY_TIMEOUT_S: float = 0.5
#: An axis whose heartbeat is missing this long while its FEEDBACK is missing is lost [s].
AXIS_TIMEOUT_S: float = 0.5


def ticks_from_s(seconds: float) -> int:
    """Convert seconds to whole MSRC ticks (rounded to nearest)."""
    return int(round(seconds * TICK_HZ))


def s_from_ticks(ticks: int) -> float:
    """Convert MSRC ticks to seconds."""
    return ticks / TICK_HZ

#: The generic profile's settable timings, defaults [ms] (SPEC.md, "The generic profile"): drives
#: boot in about a second and take tens of milliseconds per CiA 402 transition.
GENERIC_BOOT_MS: int = 1000
GENERIC_TRANSITION_MS: int = 10
