"""Quiet slices in one compiled call: both axes' task tables and the plant, slice after slice, for
as long as nothing reaches an axis and no firmware timer runs out.

Between two bus events (a SYNC, the FEEDBACKs, the DEMANDs: a few per 10 ms period) most slices
are quiet: no frame arrives, none leaves, and the tasks reduce to the control path
(``axis_fw.quiet_cycle``). :func:`run_quiet` runs as many as it may in calls of :func:`_slices`,
which does what the rig's tick loop does, tick by tick:

* each axis's slice (``axis_fw.quiet_cycle.run_slice``), axis 0 first; a read slice reads the
  angle after the PWM interval before it, with the resolver's noise block and index
  (``resolver.reading``, as ``Resolver.read``);
* the plant's PWM intervals with the plant's own compiled RK4 kernel (``hil.plant.equations``): at the
  first even slice of a cycle in the run, every interval of the cycle that ends in the run at
  once (their duties are the front buffer's, fixed until the next slice 0), each added to the
  plant time;
* at a cycle's end, the hard-stop contacts (``equations.stop_engaged``, as ``Rig._check_stops``).

It stops before a slice that needs a fresh noise block or that :func:`~axis_fw.quiet_cycle.refuses`,
at the firmwares' tasks and timers (``quiet_limit``), after a cycle that set Dangerflag (Safety
acts on it in the next slice), and at the bus model's next wake-up that may reach an axis
(``EmbeddedBus.reaches_axes``; the others only complete the axes' own frames and are handled
after the run, in time order). A wake-up that only delivers frames is handled at its tick and the
run goes on. The result is the tick loop's, bit for bit (``tests/test_quiet_run.py``,
``tests/test_fast_paths.py``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from axis_fw import quiet_cycle as qc
from hil.plant.equations import INDUCTIVE_JIT, STATIC_JIT, contact_begins, stop_engaged
from hil.plant.resolver import reading
from protocol.compiled import njit, njit_inline
from protocol.timing import TICK_S

if TYPE_CHECKING:
    from hil.rig import Rig

_H_S = 2 * TICK_S  #: one PWM hold interval [s] (``rig.PLANT_STEP_TICKS``)
#: Shorter quiet runs are left to the rig's batched cycles, which cost less than a call's packing
#: and unpacking for a few slices [slices]
MIN_SLICES: int = 6


@njit_inline
def _duties(fi: Any, smpv: Any, j0: int, j1: int, seq: Any) -> None:
    """The duties [0..1] the board shows in PWM intervals ``j0 .. j1 - 1`` of this cycle (the SMPV
    sets of the front buffer), or the stage off (``equations.OFF``)."""
    for j in range(j0, j1):
        o = 3 * (j - j0)
        if fi[qc.OUTPUTS]:
            for p in range(3):
                seq[o + p] = smpv[fi[qc.FRONT + p], j] / 256.0
        else:
            seq[o] = -1.0
            seq[o + 1] = 0.0
            seq[o + 2] = 0.0


@njit_inline
def _reading(x_rad: float, noise: Any, ni: Any, amp: Any, a: int) -> int:
    """``Resolver.read`` of axis ``a`` at ``x_rad`` [counts], with its noise block and index."""
    n = 0
    if amp[a]:
        n = noise[ni[a]]
        ni[a] += 1
    return reading(x_rad, n)


@njit_inline
def _integrate(inductive: bool, x: Any, k: Any, seq1: Any, seq2: Any, n: int, foff: float,
               pos: Any, t: Any) -> None:
    """``n`` PWM intervals of the plant (``Plant.step_many``), each added to the plant time."""
    if inductive:
        INDUCTIVE_JIT(x, k, seq1, seq2, n, _H_S, foff, pos)
    else:
        STATIC_JIT(x, k, seq1, seq2, n, _H_S, foff, pos)
    for _ in range(n):
        t[0] += _H_S


@njit
def _slices(n_max: int, inductive: bool, x: Any, k: Any, foff: float, t: Any, fi0: Any, ff0: Any,
            fi1: Any, ff1: Any, noise0: Any, noise1: Any, io: Any, amp: Any, smpv: Any, sine: Any,
            stops: Any) -> int:
    """Up to ``n_max`` quiet slices of both axes (in step); returns how many ran. ``t`` = [plant
    time s], ``io`` = [each resolver's next noise index (2), hard-stop contacts, in a stop now],
    ``amp`` = each resolver's noise amplitude (0: none), ``stops`` = (A1 low, A1 high, q2 low,
    q2 high) [rad].

    At the first even slice of a cycle in the run, the plant integrates every PWM interval of the
    cycle that ends in the run at once (their duties are the front buffer's, fixed until the next
    slice 0), recording the angles after each, from which the read slices read."""
    seq1 = np.empty(24)
    seq2 = np.empty(24)
    pos = np.empty(16)
    x_saved = x.copy()  # the plant before the last integration
    t_saved = t[0]
    j_first = 0  # the first interval in ``pos``
    j_next = 0  # the next interval to integrate
    done = 0
    while done < n_max:
        s = fi0[qc.TC]
        read = qc.is_read_slice(s)
        if (read and ((amp[0] and io[0] >= len(noise0)) or (amp[1] and io[1] >= len(noise1)))
                or qc.refuses(fi0, ff0, s) or qc.refuses(fi1, ff1, s)):
            # a fresh noise block (drawn in Python, in the tick loop's order) or a slice the rig
            # runs itself: the plant goes back to the end of the intervals of the slices run
            j_end = (s + 1) // 2
            if s and j_next > j_end:
                x[:] = x_saved
                t[0] = t_saved
                _integrate(inductive, x, k, seq1, seq2, j_end - j_first, foff, pos, t)
            break
        r0 = 0
        r1 = 0
        if read:  # the angle after the interval before (integrated at the slice before)
            if done == 0:
                a0 = x[0]
                a1 = x[1]
            else:
                i = 2 * ((s - 1) // 2 - j_first)
                a0 = pos[i]
                a1 = pos[i + 1]
            r0 = _reading(a0, noise0, io, amp, 0)
            r1 = _reading(a1, noise1, io, amp, 1)
        qc.run_slice(fi0, ff0, r0, sine)  # the tick loop: axis 0's slice, then axis 1's
        qc.run_slice(fi1, ff1, r1, sine)
        if not s & 1 and (done == 0 or s == 0 or s // 2 >= j_next):
            # Actuation wrote set s / 2: the intervals of this cycle from here to the run's end
            j0 = s >> 1
            j1 = min(8, j0 + (n_max - done + 1) // 2)
            _duties(fi0, smpv, j0, j1, seq1)
            _duties(fi1, smpv, j0, j1, seq2)
            x_saved[:] = x
            t_saved = t[0]
            _integrate(inductive, x, k, seq1, seq2, j1 - j0, foff, pos, t)
            j_first = j0
            j_next = j1
        done += 1
        if s == 15:  # the cycle's end: hard stops (Rig._check_stops), Dangerflag
            a1 = x[0]
            inside = stop_engaged(a1, x[1] - a1, stops[0], stops[1], stops[2], stops[3])
            if contact_begins(inside, io[3] != 0):
                io[2] += 1
            io[3] = 1 if inside else 0
            if fi0[qc.DANGER] or fi1[qc.DANGER]:
                break  # Safety faults in the next slice
    return done


def _limit(rig: Rig, tick: int) -> tuple[int, bool]:
    """The last tick the quiet slices may reach from ``rig.now`` [ticks], and whether what bounds
    it is a wake-up of the bus model that only delivers frames (the run may go on after it)."""
    fw0, fw1 = rig.firmwares
    last = min(tick, qc.quiet_limit(fw0))
    if last <= rig.now:
        return last, False
    last = min(last, qc.quiet_limit(fw1))
    model = rig._bus_model
    if model is not None and rig.wake_tick <= last and model.reaches_axes():
        return rig.wake_tick - 1, model.wake_delivers_only(rig.wake_tick)
    return last, False


def run_quiet(rig: Rig, tick: int) -> int:
    """Run the quiet slices from ``rig.now`` towards ``tick``; returns the slices run (0: fewer
    than :data:`MIN_SLICES` were quiet, and none ran).

    A wake-up of the bus model that may reach an axis ends a run of :func:`_slices`. If it only
    delivers frames, it is handled at its tick as the tick loop handles it (the firmwares' clocks
    at the tick before, the rig's at the wake-up) and the run goes on with the slices that are
    still quiet, without going back to Python objects in between."""
    now = rig.now
    fw0, fw1 = rig.firmwares
    if (fw0.now != now or fw1.now != now or fw0.tc != fw1.tc or rig._pending
            or fw0.board.rdc is not rig._readers[0] or fw1.board.rdc is not rig._readers[1]
            or "tick" in fw0.__dict__ or "tick" in fw1.__dict__):
        return 0  # out of step, or a resolver or a tick replaced (fault injection, tests)
    if rig._runs_table is None:
        rig._runs_table = qc.runs_the_task_table(fw0) and qc.runs_the_task_table(fw1)
    if not rig._runs_table:
        return 0
    last, goes_on = _limit(rig, tick)
    if last - now < (1 if goes_on else MIN_SLICES):
        return 0
    plant = rig.plant
    st = plant.state
    res = plant.resolvers
    fi0, ff0 = qc.pack(fw0)
    fi1, ff1 = qc.pack(fw1)
    io = np.array([res[0]._i, res[1]._i, rig.hard_stop_contacts, rig._in_stop], dtype=np.int64)
    t = np.array([st.t_s])
    consts = rig._quiet_consts
    if consts is None:  # what stays for the rig's life: noise amplitudes, stops, decay factors
        inductive = plant.inductance
        consts = rig._quiet_consts = (
            inductive, plant._foff(_H_S) if inductive else 0.0,
            np.array([res[0].amplitude, res[1].amplitude], dtype=np.int64), np.array(rig._stops))
    inductive, foff, amp, stops = consts
    done = 0
    while True:
        want = last - now - done
        done += _slices(want, inductive, st.x, plant._k_arr, foff, t, fi0, ff0, fi1, ff1,
                        res[0].noise_block, res[1].noise_block, io, amp, qc.SMPV_ARRAY,
                        qc.SINE_ARRAY, stops)
        if now + done < last or not goes_on:
            break
        # the wake-up at the start of the next tick: frames into the mailboxes
        fw0.now = fw1.now = rig.now = last
        fw0.tc = fw1.tc = int(fi0[qc.TC])
        rig.now = last + 1
        rig._on_wake(last + 1)
        rig.now = last
        if fw0.tx or fw1.tx:  # a frame received made an EMCY: the tick loop sends it
            break
        last, goes_on = _limit(rig, tick)
        if last <= now + done:
            break
    if done == 0:
        return 0
    qc.unpack(fw0, fi0, ff0)
    qc.unpack(fw1, fi1, ff1)
    res[0]._i, res[1]._i, contacts, in_stop = io.tolist()
    st.t_s = float(t[0])
    rig.hard_stop_contacts = contacts
    rig._in_stop = bool(in_stop)
    rig.now = now + done
    rig.slices_batched += done
    rig.quiet_slices += done
    if rig.wake_tick <= rig.now:  # the axes' frames completed meanwhile, in their time order
        rig._on_wake(rig.now)
    return done
