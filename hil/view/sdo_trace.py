"""SDO transfers seen on the bus, one line each: the request and response frames of a node's SDO
channel (CiA 301: expedited and segmented upload and download, aborts) put back together, the
value typed and named by the EDS (python-canopen's ``import_od``, as the master does), the command
bytes read with ``protocol.sdo``'s constants.

Block transfers (``CCS_BLOCK_UPLOAD``, ``CCS_BLOCK_DOWNLOAD``) are reported frame by frame as such
(not assembled); their aborts end them.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any

import canopen

from protocol import sdo


@dataclass
class SdoTransfer:
    """One SDO transfer of one node: ``write`` (download) or ``read`` (upload)."""

    node: int
    kind: str  #: "read" or "write"
    index: int
    subindex: int
    t_start_s: float  #: the initiate request [s of bus time]
    t_end_s: float = 0.0  #: the last frame [s]
    data: bytearray = field(default_factory=bytearray)
    abort: int | None = None  #: CiA 301 abort code, if aborted
    last_segment: bool = False  #: a download's last segment has been sent


class SdoTracker:
    """Feeds on SDO frames (``feed``); returns each transfer as it completes."""

    def __init__(self, od: Any) -> None:
        self.od = od  #: a canopen ObjectDictionary (the EDS)
        self._open: dict[int, SdoTransfer] = {}
        self._request_t: dict[int, float] = {}
        #: request -> response times [s], each answered client frame
        self.round_trips_s: list[float] = []

    def feed(self, t_s: float, node: int, to_node: bool, data: bytes) -> SdoTransfer | None:
        if len(data) < 8:
            return None
        if to_node:
            self._request_t[node] = t_s
            return self._client(t_s, node, data)
        t_req = self._request_t.pop(node, None)
        if t_req is not None:
            self.round_trips_s.append(t_s - t_req)
        return self._server(t_s, node, data)

    def _client(self, t_s: float, node: int, data: bytes) -> SdoTransfer | None:
        cmd = data[0]
        ccs = sdo.specifier(cmd)
        index, sub = struct.unpack_from("<HB", data, 1)
        if ccs == sdo.CCS_INITIATE_DOWNLOAD:
            tr = self._open[node] = SdoTransfer(node, "write", index, sub, t_s)
            if cmd & sdo.EXPEDITED_BIT:
                tr.data += data[4:4 + sdo.expedited_size(cmd)]
                tr.last_segment = True
        elif ccs == sdo.CCS_INITIATE_UPLOAD:
            self._open[node] = SdoTransfer(node, "read", index, sub, t_s)
        elif ccs == sdo.CCS_DOWNLOAD_SEGMENT:
            seg = self._open.get(node)
            if seg is not None and seg.kind == "write":
                seg.data += data[1:8 - sdo.unused_bytes(cmd)]
                seg.last_segment = bool(cmd & sdo.LAST_SEGMENT_BIT)
        elif ccs == sdo.CCS_ABORT:
            return self._aborted(t_s, node, index, sub, data)
        elif ccs in (sdo.CCS_BLOCK_UPLOAD, sdo.CCS_BLOCK_DOWNLOAD):
            self._open.pop(node, None)
        return None

    def _server(self, t_s: float, node: int, data: bytes) -> SdoTransfer | None:
        cmd = data[0]
        scs = sdo.specifier(cmd)
        if scs == sdo.SCS_ABORT:
            index, sub = struct.unpack_from("<HB", data, 1)
            return self._aborted(t_s, node, index, sub, data)
        tr = self._open.get(node)
        if tr is None:
            return None
        tr.t_end_s = t_s
        done = False
        if scs == sdo.SCS_INITIATE_DOWNLOAD and tr.kind == "write":
            done = tr.last_segment
        elif scs == sdo.SCS_DOWNLOAD_SEGMENT and tr.kind == "write":
            done = tr.last_segment
        elif scs == sdo.SCS_INITIATE_UPLOAD and tr.kind == "read":
            if cmd & sdo.EXPEDITED_BIT:
                tr.data += data[4:4 + sdo.expedited_size(cmd)]
                done = True
        elif scs == sdo.SCS_UPLOAD_SEGMENT and tr.kind == "read":
            tr.data += data[1:8 - sdo.unused_bytes(cmd)]
            done = bool(cmd & sdo.LAST_SEGMENT_BIT)
        if done:
            del self._open[node]
            return tr
        return None

    def _aborted(self, t_s: float, node: int, index: int, sub: int, data: bytes) -> SdoTransfer:
        tr = self._open.pop(node, None) or SdoTransfer(node, "?", index, sub, t_s)
        tr.t_end_s = t_s
        tr.abort = struct.unpack_from("<I", data, 4)[0]
        return tr

    # ------------------------------------------------------------------ one line
    def _entry(self, index: int, sub: int) -> Any:
        try:
            obj = self.od[index]
        except KeyError:
            return None
        if isinstance(obj, canopen.objectdictionary.ODVariable):
            return obj
        try:
            return obj[sub]
        except KeyError:
            return None

    def describe(self, tr: SdoTransfer) -> str:
        """``axis 1 SDO write 0x6060:00 Modes of operation = -1 (1 byte, 0.12 ms)``: names and
        types from the EDS; raw bytes when the EDS does not know the entry."""
        var = self._entry(tr.index, tr.subindex)
        where = f"0x{tr.index:04X}:{tr.subindex:02X}"
        name = var.name if var is not None else "(not in the EDS)"
        if var is not None and getattr(var, "parent", None) is not None \
                and not isinstance(var.parent, canopen.ObjectDictionary):
            name = f"{var.parent.name}: {var.name}"
        head = f"axis {tr.node} SDO {tr.kind} {where} {name}"
        ms = f"{(tr.t_end_s - tr.t_start_s) * 1e3:.2f} ms"
        if tr.abort is not None:
            return f"{head} aborted 0x{tr.abort:08X} ({sdo.describe_abort(tr.abort)}) ({ms})"
        n = len(tr.data)
        return (f"{head} = {self._value(var, bytes(tr.data))} "
                f"({n} byte{'' if n == 1 else 's'}, {ms})")

    @staticmethod
    def _value(var: Any, raw: bytes) -> str:
        if var is None:
            return raw.hex(" ") or "(no data)"
        try:
            v = var.decode_raw(raw)
        except Exception:  # a length that does not fit the EDS type: show the bytes
            return raw.hex(" ")
        if isinstance(v, int) and not isinstance(v, bool) and v >= 0 and len(raw) > 1:
            return f"{v} (0x{v:0{2 * len(raw)}X})"
        return repr(v) if isinstance(v, str) else str(v)
