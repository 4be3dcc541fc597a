"""ISO 11898-1 fault confinement: a node's error counters and error state.

Rules implemented (numbering after ISO 11898-1:2015, 12.1.4):

* rule 1: a receiver detecting an error: REC += 1;
* rule 3: a transmitter sending an error flag: TEC += 8, except (3a) an error-passive transmitter that
  detects an ACK error and sees no dominant bit during its passive error flag (no other node on the bus):
  TEC unchanged;
* rule 7: a successful transmission (ACK received, no error up to the end of EOF): TEC -= 1 if TEC > 0;
* rule 8: a successful reception: REC -= 1 if 1 <= REC <= 127; if REC > 127 it is set to
  ``rec_after_passive`` (ISO allows any value 119..127; we use 127 by default);
* error-passive when TEC > 127 or REC > 127; error-active again when both are <= 127; bus-off when
  TEC > 255; a bus-off node returns to error-active with TEC = REC = 0 after 128 occurrences of
  11 consecutive recessive bits (counted by the bus model, see ``hil.canbus.model``).

Not modelled: rule 2 (REC += 8 for the receiver that first sees a dominant bit after its error flag: in this
model all nodes detect an error at the same bit), rules 4-6 (bit errors during error/overload flags,
more than 7 dominant bits after a flag), exception 3b (stuff error during arbitration), overload frames.
REC saturates at 255 (it does not lead to bus-off).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

#: Counters above this make a node error-passive.
PASSIVE_LIMIT: int = 127
#: TEC above this makes a node bus-off.
BUS_OFF_LIMIT: int = 255
#: REC saturates here.
REC_MAX: int = 255
#: Transmit error increment (rule 3).
TEC_ERROR_STEP: int = 8
#: Bus-off recovery: this many sequences ...
RECOVERY_SEQUENCES: int = 128
#: ... of this many consecutive recessive bits [bit times].
RECOVERY_SEQUENCE_BITS: int = 11


class ErrorState(str, Enum):  # noqa: UP042 (str() and format() of the members stay as before)
    """Fault-confinement state of a node."""

    ACTIVE = "error-active"
    PASSIVE = "error-passive"
    BUS_OFF = "bus-off"


@dataclass
class ErrorCounters:
    """TEC, REC and the state they imply; each update returns ``(old, new)`` when the state changed."""

    tec: int = 0
    rec: int = 0
    state: ErrorState = ErrorState.ACTIVE
    rec_after_passive: int = PASSIVE_LIMIT

    def __post_init__(self) -> None:
        if not 119 <= self.rec_after_passive <= PASSIVE_LIMIT:
            raise ValueError("rec_after_passive must be within 119..127 (ISO 11898-1 rule 8)")

    def _settle(self) -> tuple[ErrorState, ErrorState] | None:
        old = self.state
        if old is ErrorState.BUS_OFF:
            return None  # only recover() leaves bus-off
        if self.tec > BUS_OFF_LIMIT:
            new = ErrorState.BUS_OFF
        elif self.tec > PASSIVE_LIMIT or self.rec > PASSIVE_LIMIT:
            new = ErrorState.PASSIVE
        else:
            new = ErrorState.ACTIVE
        self.state = new
        return None if new is old else (old, new)

    def transmit_error(self, *, lone_ack_error: bool = False) -> tuple[ErrorState, ErrorState] | None:
        """Rule 3 (with exception 3a when ``lone_ack_error`` and error-passive)."""
        if lone_ack_error and self.state is ErrorState.PASSIVE:
            return None
        self.tec += TEC_ERROR_STEP
        return self._settle()

    def receive_error(self) -> tuple[ErrorState, ErrorState] | None:
        """Rule 1."""
        self.rec = min(REC_MAX, self.rec + 1)
        return self._settle()

    def transmit_ok(self) -> tuple[ErrorState, ErrorState] | None:
        """Rule 7 (error-active with TEC = 0 and REC <= 127: nothing changes)."""
        if self.tec > 0:
            self.tec -= 1
        elif self.state is ErrorState.ACTIVE and self.rec <= PASSIVE_LIMIT:
            return None
        return self._settle()

    def receive_ok(self) -> tuple[ErrorState, ErrorState] | None:
        """Rule 8 (error-active with REC = 0 and TEC <= 127: nothing changes)."""
        if self.rec > PASSIVE_LIMIT:
            self.rec = self.rec_after_passive
        elif self.rec > 0:
            self.rec -= 1
        elif self.state is ErrorState.ACTIVE and self.tec <= PASSIVE_LIMIT:
            return None
        return self._settle()

    def set(self, tec: int, rec: int) -> tuple[ErrorState, ErrorState] | None:
        """Test hook: set both counters (TEC > 255 forces bus-off)."""
        if tec < 0 or rec < 0:
            raise ValueError("counters are non-negative")
        self.tec, self.rec = tec, min(REC_MAX, rec)
        if self.state is ErrorState.BUS_OFF and tec <= BUS_OFF_LIMIT:
            self.state = ErrorState.ACTIVE if max(tec, rec) <= PASSIVE_LIMIT else ErrorState.PASSIVE
            return ErrorState.BUS_OFF, self.state
        return self._settle()

    def recover(self) -> tuple[ErrorState, ErrorState] | None:
        """Bus-off recovery: error-active with both counters 0."""
        old = self.state
        self.tec = self.rec = 0
        self.state = ErrorState.ACTIVE
        return None if old is ErrorState.ACTIVE else (old, ErrorState.ACTIVE)
