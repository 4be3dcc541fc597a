"""The master's per-period fast paths against independent references, bit for bit.

* the VD / PD models (Eqs 2-79, 4-33, errata 2 and 14) on pairs of floats, as the FDC law
  evaluates them once a sample, against a plain numpy transcription of the equations on arrays
  (the form they had before the pair path existed);
* the FDC-PD law (Eq 5-2 with Eq 4-33) against a numpy transcription of it;
* the frames the master encodes once (SYNC per counter, its heartbeat) against ``protocol``'s
  encoder, and a received payload decoded once against ``protocol``'s decoder.
"""

from __future__ import annotations

from collections import deque

import can
import numpy as np
import pytest

from master.control import FdcPd, pd_gains
from master.master import MASTER_NODE_ID, Master
from master.models import THETA_TABLE_3_3, coriolis_ratio, inverse_pd, inverse_vd
from protocol import messages as m
from protocol.states import NmtState

TH = THETA_TABLE_3_3
DT = 0.01


# ----------------------------------------------------------------- references (numpy on arrays)
def _ref_ratio(A0: np.ndarray, A1: np.ndarray) -> np.ndarray:
    phi0 = A0[..., 1] - A0[..., 0]
    phi1 = A1[..., 1] - A1[..., 0]
    half = 0.5 * (phi1 - phi0)
    sinc = np.where(np.abs(half) < 1e-8, 1.0 - half * half / 6.0,
                    np.sin(half) / np.where(half == 0, 1.0, half))
    return np.sin(0.5 * (phi0 + phi1)) * sinc


def _ref_vd(A0: np.ndarray, A1: np.ndarray, W0: np.ndarray, W1: np.ndarray) -> np.ndarray:
    C0 = np.cos(A0[..., 1] - A0[..., 0])
    C1 = np.cos(A1[..., 1] - A1[..., 0])
    h1 = (TH.t1 * W1[..., 0] + TH.t2 * C1 * W1[..., 1]) - (TH.t1 * W0[..., 0] + TH.t2 * C0 * W0[..., 1])
    h2 = (TH.t2 * C1 * W1[..., 0] + TH.t3 * W1[..., 1]) - (TH.t2 * C0 * W0[..., 0] + TH.t3 * W0[..., 1])
    c = 0.5 * TH.t2 * (W1[..., 0] * W0[..., 1] + W0[..., 0] * W1[..., 1]) * _ref_ratio(A0, A1)
    u1 = h1 / DT - c + TH.t4 * 0.5 * (W0[..., 0] + W1[..., 0])
    u2 = h2 / DT + c + TH.t5 * 0.5 * (W0[..., 1] + W1[..., 1])
    return np.stack([u1, u2], axis=-1)


def _ref_velocity(a0: np.ndarray, am1: np.ndarray, am2: np.ndarray, am3: np.ndarray) -> np.ndarray:
    return (11.0 * a0 - 18.0 * am1 + 9.0 * am2 - 2.0 * am3) / (6.0 * DT)


def _ref_pd(Ap1: np.ndarray, A0: np.ndarray, Am1: np.ndarray, Am2: np.ndarray,
            Am3: np.ndarray) -> np.ndarray:
    return _ref_vd(A0, Ap1, _ref_velocity(A0, Am1, Am2, Am3), _ref_velocity(Ap1, A0, Am1, Am2))


def _samples(n: int, seed: int = 3) -> list[np.ndarray]:
    """Five arrays [n, 2] of angles; some sample pairs with φ(k+1) - φ(k) tiny or zero (the
    small-angle branch of r)."""
    rng = np.random.default_rng(seed)
    X = [rng.normal(scale=1.5, size=(n, 2)) for _ in range(5)]
    X[1][: n // 4] = X[0][: n // 4] + rng.normal(scale=1e-9, size=(n // 4, 2))
    X[1][n // 4: n // 3] = X[0][n // 4: n // 3]
    return X


def _pairs(X: list[np.ndarray], i: int) -> list[tuple[float, float]]:
    return [(float(x[i, 0]), float(x[i, 1])) for x in X]


# ----------------------------------------------------------------- models
def test_models_on_pairs_equal_the_array_reference() -> None:
    X = _samples(400)
    ref_vd = _ref_vd(X[0], X[1], X[2], X[3])
    ref_pd = _ref_pd(*X)
    ref_r = _ref_ratio(X[0], X[1])
    for i in range(len(X[0])):
        p = _pairs(X, i)
        assert inverse_vd(TH, p[0], p[1], p[2], p[3], DT) == tuple(ref_vd[i].tolist())
        assert inverse_pd(TH, *p, DT) == tuple(ref_pd[i].tolist())
        assert coriolis_ratio(p[0], p[1]) == ref_r[i]


def test_models_on_arrays_equal_the_reference() -> None:
    X = _samples(300, seed=4)
    assert np.array_equal(inverse_vd(TH, X[0], X[1], X[2], X[3], DT), _ref_vd(X[0], X[1], X[2], X[3]))
    assert np.array_equal(inverse_pd(TH, *X, DT), _ref_pd(*X))
    assert np.array_equal(coriolis_ratio(X[0], X[1]), _ref_ratio(X[0], X[1]))
    one = [x[7] for x in X]  # one sample as 2-arrays: an array back
    assert np.array_equal(inverse_pd(TH, *one, DT), _ref_pd(*one))


# ----------------------------------------------------------------- the FDC-PD law
class _RefFdcPd:
    """Eq 5-2 with Eq 4-33 on numpy 2-arrays, no held demands."""

    def __init__(self, pole: float, n_gains: int, A0: np.ndarray) -> None:
        self.gains = pd_gains(pole, n_gains)
        self.A = deque([A0.copy() for _ in range(4)], maxlen=4)
        self.E = deque([np.zeros(2) for _ in self.gains], maxlen=len(self.gains))

    def demand(self, A: np.ndarray, Ad: np.ndarray, Ad1: np.ndarray) -> np.ndarray:
        self.A.appendleft(A)
        self.E.appendleft(Ad - A)
        a_star = Ad1.copy()
        for k, e in zip(self.gains, self.E):
            a_star = a_star + k * e
        h = self.A
        return _ref_pd(a_star, h[0], h[1], h[2], h[3])


@pytest.mark.parametrize("pole, n_gains", [(0.6, 4), (0.778, 3)])
def test_fdc_pd_equals_the_array_reference(pole: float, n_gains: int) -> None:
    rng = np.random.default_rng(11)
    A0 = rng.normal(size=2)
    law = FdcPd(TH, DT, pole, n_gains)
    law.reset(A0)
    ref = _RefFdcPd(pole, n_gains, A0)
    nothing_held = np.zeros((2, 2), dtype=bool)
    for k in range(80):
        A, Ad, Ad1 = (rng.normal(scale=0.3, size=2) for _ in range(3))
        u = law.demand(A, Ad, Ad1, nothing_held if k % 2 else None)
        assert isinstance(u, np.ndarray) and u.shape == (2,)
        assert np.array_equal(u, ref.demand(A, Ad, Ad1))


# ----------------------------------------------------------------- frames
class _Bus:
    def __init__(self) -> None:
        self.sent: list[tuple[int, bytes]] = []

    def send(self, msg: can.Message) -> None:
        self.sent.append((msg.arbitration_id, bytes(msg.data)))


class _Clock:
    def now(self) -> float:
        return 0.0

    async def sleep_until(self, t_s: float) -> None:
        return None


def test_frames_encoded_once_equal_protocols() -> None:
    bus = _Bus()
    dut = Master(bus, _Clock())  # type: ignore[arg-type]
    for _ in range(2):  # the second round from the kept encodings
        for counter in range(1, 241):
            dut._send_sync(counter)
    expected = [m.encode(m.Sync(c)) for c in range(1, 241)]
    assert bus.sent == expected + expected
    assert dut._heartbeat_raw == m.encode(m.Heartbeat(MASTER_NODE_ID, int(NmtState.OPERATIONAL)))


def test_a_repeated_payload_decodes_as_protocol_does() -> None:
    seen: list[m.Frame] = []
    dut = Master(_Bus(), _Clock(), on_frame=seen.append)  # type: ignore[arg-type]
    frames = [(0x281, bytes([0x10, 0x27, 0xFF, 0, 0])), (0x281, bytes([0x10, 0x27, 0xFF, 0, 0])),
              (0x181, bytes([0x27, 0, 0xE8, 3, 0, 0, 5, 1])), (0x281, bytes([0x11, 0x27, 0xFF, 0, 0])),
              (0x281, bytes([0x10, 0x27, 0xFF, 0, 0])), (0x281, bytes([1, 2]))]  # the last malformed
    for can_id, data in frames:
        dut.on_message(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
    assert seen == [m.decode(c, d) for c, d in frames[:-1]]
    assert dut.rx_malformed == 1
    assert dut.axes[1].last_status == m.decode(*frames[-2])
