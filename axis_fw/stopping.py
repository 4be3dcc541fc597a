"""Stops as CiA 402 defines them, done the IC DDR way: dynamic braking to standstill.

A direct-drive arm has no brake and almost no friction: a power stage switched off ("off", phases
floating) lets it coast into its hard stops. The one way this drive can slow the arm is *dynamic
braking*: all three phases at the same duty (0 V phase to phase), so the motor's back-EMF drives
current through the windings and the torque opposes the motion. Every "slow down on the slow down
ramp" or "on the quick stop ramp" of CiA 402's option codes (0x605A..0x605E) is that brake here;
the quick stop deceleration 0x6085 states the mean deceleration it reaches (the conformance suite
checks the measured time to standstill against it).

A *braked stop* holds the demand at 0 (power stage on, all phases at one duty) until the axis is at
standstill (:func:`at_standstill`), then does what the stop was for: a CiA 402 transition (T5, T8,
T9 after the drive function was kept running through the ramp, as CiA 402 says for option code 1;
T12 at the end of a quick stop; T14 at the end of a fault reaction) or an NMT reset. Only then may
the stage go off. While a braked stop runs the firmware's Python path runs (``axis_fw.quiet_cycle``
does not compile it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from protocol.dictionary import Ix
from protocol.timing import TICK_HZ

if TYPE_CHECKING:
    from axis_fw.firmware import AxisFirmware

#: Standstill is judged over windows of this length [ticks] (10 ms)
STANDSTILL_WINDOW_TICKS: int = TICK_HZ // 100
#: ... as a mean position (of the window's filtered positions, one per 1.5 kHz cycle: the mean
#: of 15 is well below the resolver noise of 3 noise bits) that moved at most this much from the
#: window before [counts] (3 counts in 10 ms = 1.6 deg/s)
STANDSTILL_COUNTS: int = 3
#: ... in this many windows in a row (50 ms): a joint passing through zero speed (the elbow,
#: pushed by the braking shoulder) is not at standstill
STANDSTILL_WINDOWS: int = 5

#: Controlword bit 8: halt (CiA 402).
HALT_BIT: int = 0x0100


@dataclass
class BrakedStop:
    """A braked stop in progress."""

    then: Callable[[], None] | None  #: what follows standstill (None: stay braked)
    started: int  #: tick the brake was applied [ticks]
    ref_position: int  #: position at the start of the present standstill window [counts]
    ref_tick: int  #: start of the present standstill window [ticks]
    still_at: int = -1  #: tick standstill was seen [ticks]; -1 not yet
    still_windows: int = 0  #: windows in a row the position stayed within STANDSTILL_COUNTS
    window_sum: int = 0  #: sum of the filtered positions of the present window [counts]
    window_n: int = 0  #: how many
    last_mean: float | None = None  #: the mean position of the window before [counts]
    #: an NMT reset node waits for this stop: no other stop replaces it
    final: bool = False


def option(fw: AxisFirmware, index: int) -> int:
    """An option code (0x605A..0x605E) as the store holds it."""
    return int(fw.store.get(index))


def begin(fw: AxisFirmware, then: Callable[[], None] | None, final: bool = False) -> None:
    """Brake from now on (demand 0, stage on) and run ``then`` at standstill."""
    fw.stop = BrakedStop(then, fw.now, fw.position, fw.now, final=final)
    fw.zero_outputs()


def cancel(fw: AxisFirmware) -> None:
    fw.stop = None


def at_standstill(stop: BrakedStop, now: int, position: int) -> bool:
    """Standstill detection: the mean filtered position of a window of
    :data:`STANDSTILL_WINDOW_TICKS` moved at most :data:`STANDSTILL_COUNTS` from the window
    before's, for :data:`STANDSTILL_WINDOWS` windows in a row."""
    stop.window_sum += position
    stop.window_n += 1
    if now - stop.ref_tick < STANDSTILL_WINDOW_TICKS:
        return False
    mean = stop.window_sum / stop.window_n
    last = stop.last_mean
    if last is not None and abs(mean - last) <= STANDSTILL_COUNTS:
        stop.still_windows += 1
    else:
        stop.still_windows = 0
    stop.last_mean = mean
    stop.window_sum = stop.window_n = 0
    stop.ref_position, stop.ref_tick = position, now
    return stop.still_windows >= STANDSTILL_WINDOWS


def step(fw: AxisFirmware) -> None:
    """Application's work while a braked stop runs: demand 0; at standstill, what follows. A stop
    that stays braked (``then`` None) keeps judging: it shows standstill (statusword bit 10) only
    while the axis is still."""
    stop = fw.stop
    assert stop is not None
    fw.demand_request = 0
    still = at_standstill(stop, fw.now, fw.position)
    if not still:
        if stop.still_windows == 0:
            stop.still_at = -1
        return
    if stop.still_at >= 0:
        return
    stop.still_at = fw.now
    fw.last_stop_ticks = fw.now - stop.started
    then = stop.then
    if then is not None:
        fw.stop = None
        then()


def standstill(fw: AxisFirmware) -> bool:
    """A braked stop runs and the axis is at standstill (CiA 402 statusword bit 10 in QUICK STOP
    ACTIVE: "target reached", the drive is at rest)."""
    return fw.stop is not None and fw.stop.still_at >= 0


def halted(fw: AxisFirmware) -> bool:
    """Controlword bit 8 (halt) is set: operation enabled brakes to standstill and stays there
    (0x605D 1 or 2: both ramps are the dynamic brake)."""
    return bool(fw.drive.controlword & HALT_BIT)


def quick_stop_brakes(fw: AxisFirmware) -> bool:
    """0x605A: quick stop brakes (1, 2, 5, 6) or disables the drive function at once (0)."""
    return option(fw, Ix.QUICK_STOP_OPTION) != 0


def quick_stop_stays(fw: AxisFirmware) -> bool:
    """0x605A 5, 6: the drive stays in QUICK STOP ACTIVE after standstill."""
    return option(fw, Ix.QUICK_STOP_OPTION) in (5, 6)


def fault_reaction_brakes(fw: AxisFirmware) -> bool:
    """0x605E: the fault reaction brakes (1, 2) or disables the drive function at once (0)."""
    return option(fw, Ix.FAULT_REACTION_OPTION) != 0


def transition_brakes(fw: AxisFirmware, index: int) -> bool:
    """0x605B / 0x605C: option code 1 brakes to standstill before the transition."""
    return option(fw, index) == 1
