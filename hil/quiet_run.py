"""Quiet cycles in one compiled call: both axes' task tables and the plant, cycle after cycle, for
as long as nothing happens on the bus and no firmware timer runs out.

Between two bus events (a SYNC, the FEEDBACKs, the DEMANDs: a few per 10 ms period) most 16-slice
cycles are quiet: no frame arrives, none leaves, and the tasks reduce to the control path
(``axis_fw.quiet_cycle``). :func:`run_quiet` runs as many of them as it may in one call of
:func:`_cycles`, which for each cycle

* plans the eight PWM intervals' duties of each axis from its back SMPV buffer (the one slice 0
  swaps in; ``Rig._plan``), or the stage off;
* integrates the plant over them with the plant's own compiled RK4 kernel (``hil.plant.fast``),
  exactly as ``Plant.step_many`` does, and adds the intervals to the plant time one by one;
* takes each axis's four resolver readings at the positions after intervals 0, 2, 4 and 6, with
  the resolver's noise block and index (``Resolver.read``);
* runs each axis's cycle (``axis_fw.quiet_cycle.run_cycle``);
* counts hard-stop contacts at the cycle's end (``Rig._check_stops``).

It stops before a cycle that would need a fresh noise block, or that the bus or a firmware timer
bounds (``quiet_limit``), and after a cycle that set Dangerflag (Safety acts on it in the next
slice); a cycle that would fault on the following error is undone and left to the rig. The result
is that of the batched or tick-by-tick rig, bit for bit (``tests/test_quiet_run.py``).
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from axis_fw import quiet_cycle as qc
from axis_fw.compiled import njit
from hil.plant.fast import INDUCTIVE_JIT, STATIC_JIT
from hil.plant.resolver import COUNTS_PER_RAD
from protocol.timing import SLICES_PER_CYCLE, TICK_S

if TYPE_CHECKING:
    from hil.rig import Rig

_H_S = 2 * TICK_S  #: one PWM hold interval [s] (``rig.PLANT_STEP_TICKS``)


@njit
def _cycles(n_max: int, inductive: bool, x: Any, k: Any, foff: float, t: Any, fi0: Any, ff0: Any,
            fi1: Any, ff1: Any, noise0: Any, noise1: Any, ni: Any, amp: Any, smpv: Any, sine: Any,
            stops: Any, hits: Any) -> int:
    """Up to ``n_max`` quiet cycles; returns how many ran. ``t`` = [plant time s], ``ni`` = each
    resolver's next noise index, ``amp`` = each resolver's noise amplitude (0: none), ``stops`` =
    (A1 low, A1 high, q2 low, q2 high) [rad], ``hits`` = [contacts, in a stop now]."""
    seq1 = np.empty(24)
    seq2 = np.empty(24)
    pos = np.empty(16)
    readings = np.empty(4, dtype=np.int64)
    fis = (fi0, fi1)
    ffs = (ff0, ff1)
    noises = (noise0, noise1)
    seqs = (seq1, seq2)
    done = 0
    while done < n_max:
        if (amp[0] and ni[0] + 4 > len(noise0)) or (amp[1] and ni[1] + 4 > len(noise1)):
            break  # the resolver draws a fresh block: in Python, in the tick loop's order
        saved = (x.copy(), fi0.copy(), ff0.copy(), fi1.copy(), ff1.copy())
        for a in range(2):
            fi = fis[a]
            seq = seqs[a]
            for j in range(8):
                if fi[qc.OUTPUTS]:
                    for p in range(3):
                        seq[3 * j + p] = smpv[fi[qc.BACK + p], j] / 256.0
                else:
                    seq[3 * j] = -1.0
                    seq[3 * j + 1] = 0.0
                    seq[3 * j + 2] = 0.0
        if inductive:
            INDUCTIVE_JIT(x, k, seq1, seq2, 8, _H_S, foff, pos)
        else:
            STATIC_JIT(x, k, seq1, seq2, 8, _H_S, foff, pos)
        ok = True
        for a in range(2):
            i = ni[a]
            for r in range(4):
                c = math.floor(pos[4 * r + a] * COUNTS_PER_RAD + 0.5)
                n = int(c)
                if amp[a]:
                    n += noises[a][i]
                    i += 1
                readings[r] = n & 0xFFFF
            if not qc.run_cycle(fis[a], ffs[a], readings, sine):
                ok = False
        if not ok:  # a following-error fault: undo the cycle, the rig runs it
            x[:] = saved[0]
            fi0[:] = saved[1]
            ff0[:] = saved[2]
            fi1[:] = saved[3]
            ff1[:] = saved[4]
            break
        for a in range(2):
            if amp[a]:
                ni[a] += 4
        for _ in range(8):
            t[0] += _H_S
        a1 = x[0]
        a2 = x[1]
        inside = a1 < stops[0] or a1 > stops[1] or a2 - a1 < stops[2] or a2 - a1 > stops[3]
        if inside and not hits[1]:
            hits[0] += 1
        hits[1] = 1 if inside else 0
        done += 1
        if fi0[qc.DANGER] or fi1[qc.DANGER]:
            break  # Safety faults in the next slice
    return done


def run_quiet(rig: Rig, tick: int) -> int:
    """Run the quiet whole cycles from ``rig.now`` (at a cycle's start) towards ``tick``, before
    the bus model's next wake-up; returns the cycles run (0: none was quiet)."""
    now = rig.now
    fws = rig.firmwares
    model = rig._bus_model
    wake = rig.wake_tick if model is None or model.reaches_axes() else sys.maxsize
    last = min(tick - SLICES_PER_CYCLE, wake - 1 - SLICES_PER_CYCLE,
               qc.quiet_limit(fws[0]), qc.quiet_limit(fws[1]))
    if last < now:
        return 0
    n_max = (last - now) // SLICES_PER_CYCLE + 1
    plant = rig.plant
    st = plant.state
    res = plant.resolvers
    fi0, ff0 = qc.pack(fws[0])
    fi1, ff1 = qc.pack(fws[1])
    ni = np.array([res[0]._i, res[1]._i], dtype=np.int64)
    amp = np.array([res[0].amplitude, res[1].amplitude], dtype=np.int64)
    t = np.array([st.t_s])
    hits = np.array([rig.hard_stop_contacts, rig._in_stop], dtype=np.int64)
    done = _cycles(n_max, plant.inductance, st.x, plant._k_arr,
                   plant._foff(_H_S) if plant.inductance else 0.0, t,
                   fi0, ff0, fi1, ff1, res[0].noise_block, res[1].noise_block, ni, amp,
                   qc.SMPV_ARRAY, qc.SINE_ARRAY, np.array(rig._stops), hits)
    if done == 0:
        return 0
    qc.unpack(fws[0], fi0, ff0)
    qc.unpack(fws[1], fi1, ff1)
    res[0]._i, res[1]._i = (int(v) for v in ni)
    st.t_s = float(t[0])
    rig.hard_stop_contacts = int(hits[0])
    rig._in_stop = bool(hits[1])
    rig.now = now + done * SLICES_PER_CYCLE
    rig.slices_batched += done * SLICES_PER_CYCLE
    rig.quiet_cycles += done
    if rig.wake_tick <= rig.now:  # the axes' frames completed meanwhile, in their time order
        rig._on_wake(rig.now)
    return done
