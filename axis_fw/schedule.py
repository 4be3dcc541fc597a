"""The task table: which tasks run in which of the 16 time slices (thesis Table 5.1; Fig 5.4 lost).

Sequencer and Safety run first in every slice; then the slice's group, in order. Design rules:

* Actuation every two interrupts (even slices) writes one of the eight SMPV sets, so each SMPV is
  held for two MSRC periods and the eight sets take one 16-slice cycle (1.5 kHz).
* ReadResolver four times per cycle (6 kHz) into the resolver read buffer; ProcessReadings once per
  cycle, right after the fourth reading, filters them into the 16-bit position.
* GetData (SYNC, DEMAND, MOVE) twice per cycle and SendData two slices later, so FEEDBACK leaves at
  most 10 slices (0.42 ms) after a SYNC arrives.
* GetMode (NMT, MODE, parameters, master heartbeat) once per cycle.
* Application (the local IJ controller, Eq 5-4, or RotOffset commissioning) once per cycle, on a
  fresh position; SetLimits and PhaseDemands close the cycle so the next cycle's SMPVs (written to
  the back buffer) are ready when slice 0 swaps buffers.
"""

from __future__ import annotations

SLICE_TABLE: tuple[tuple[str, ...], ...] = (
    ("actuation", "get_data"),  # 0 (swaps the SMB)
    ("read_resolver",),  # 1
    ("actuation", "send_data"),  # 2
    ("get_mode",),  # 3
    ("actuation",),  # 4
    ("read_resolver",),  # 5
    ("actuation",),  # 6
    (),  # 7  spare
    ("actuation", "get_data"),  # 8
    ("read_resolver",),  # 9
    ("actuation", "send_data"),  # 10
    (),  # 11 spare
    ("actuation",),  # 12
    ("read_resolver", "process_readings"),  # 13
    ("actuation", "application"),  # 14
    ("set_limits", "phase_demands"),  # 15
)

def slices_running(task: str) -> tuple[int, ...]:
    """The slices in which ``task`` runs."""
    return tuple(i for i, group in enumerate(SLICE_TABLE) if task in group)
