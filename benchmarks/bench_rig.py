"""How fast the emulation runs: robot seconds per wall second, and where the time goes.

    python benchmarks/bench_rig.py [--seconds 2]

Not a test (speed is measured, never asserted in tests). Reports the rig alone (two firmwares at
24 kHz + plant at 12 kHz), the firmware alone, and the plant alone.
"""

from __future__ import annotations

import argparse
import time

import can

from axis_fw.firmware import AxisFirmware
from hil.buses import fresh_virtual_channel
from hil.physical import RigParams
from hil.plant import Plant
from hil.rig import Rig
from protocol import messages as m
from protocol.states import AxisMode, NmtCommand
from protocol.timing import TICK_HZ


def bench_rig(seconds: float) -> float:
    ch = fresh_virtual_channel()
    buses = [can.Bus(interface="virtual", channel=ch) for _ in range(2)]
    rig = Rig(buses, RigParams())
    for fw in rig.firmwares:
        fw.on_frame(*m.encode(m.Nmt(int(NmtCommand.START), 0)))
        fw.on_frame(*m.encode(m.Mode(fw.node_id, int(AxisMode.POSITION))))
    t0 = time.perf_counter()
    rig.run_for(seconds)
    wall = time.perf_counter() - t0
    for b in buses:
        b.shutdown()
    return seconds / wall


def bench_firmware(seconds: float) -> float:
    fw = AxisFirmware(1)
    n = int(seconds * TICK_HZ)
    t0 = time.perf_counter()
    fw.step(n)
    return seconds / (time.perf_counter() - t0)


def bench_plant(seconds: float) -> float:
    p = Plant(RigParams())
    n = int(seconds * TICK_HZ / 2)
    h = 2 / TICK_HZ
    d = (0.55, 0.5, 0.45)
    t0 = time.perf_counter()
    for _ in range(n):
        p.step(h, d, d)
    return seconds / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=2.0, help="robot seconds per benchmark")
    a = ap.parse_args()
    print(f"rig (2 axes + plant): {bench_rig(a.seconds):6.2f} x real time")
    print(f"one firmware alone  : {bench_firmware(a.seconds):6.2f} x real time")
    print(f"plant alone         : {bench_plant(a.seconds):6.2f} x real time")


if __name__ == "__main__":
    main()
