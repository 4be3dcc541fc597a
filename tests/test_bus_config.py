"""Real interfaces as python-can users expect: --interface/--channel/--bitrate, python-can's own
configuration (environment, ~/.canrc) through can.util.load_config, and for every interface that
python-can lists (can.interfaces.VALID_INTERFACES) a run or one line saying what it needs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import can
import pytest

from hil import bus_config
from hil.buses import open_bus
from hil.cli import main


@pytest.fixture(autouse=True)
def _no_python_can_config(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """No CAN_* variables, no config file: each test sets what it needs."""
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(can.util, "CONFIG_FILES", [str(tmp_path / ".canrc")])
    monkeypatch.setattr(can, "rc", {})


def _code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


#: every interface python-can lists, but virtual (ours, in-process; run by the rest of the suite)
REAL = sorted(set(can.interfaces.VALID_INTERFACES) - {"virtual"})


@pytest.mark.parametrize("name", REAL)
def test_every_interface_without_a_channel_says_what_it_needs(
        name: str, capsys: pytest.CaptureFixture[str]) -> None:
    """`run --job movements --movements I --interface X`: a usage error naming --channel, with an
    example channel for X; no traceback (the issue: TypeError "missing 'channel'" for 13 of them)."""
    assert _code(["run", "--job", "movements", "--movements", "I", "--interface", name]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: argument --channel: --interface " + name)
    assert "e.g. --channel" in err and "Traceback" not in err


@pytest.mark.parametrize("name", REAL)
def test_every_interface_with_a_channel_runs_or_says_why_not(
        name: str, capsys: pytest.CaptureFixture[str]) -> None:
    """With `--channel 0`: one `error:` line (the vendor library is missing here, the channel is no
    multicast group, socketcand has no host/port, the kernel has no SocketCAN), exit 1 or 2, no
    traceback (the issue: kvaser NameError, neovi ImportError, udp_multicast getaddrinfo)."""
    if name == "udp_multicast":  # never opened here: it would leave the machine
        assert _code(["run", "--job", "movements", "--interface", name, "--channel", "0"]) == 2
        assert "multicast group" in capsys.readouterr().err
        return
    code = _code(["run", "--job", "movements", "--movements", "I", "--robot", "design",
                  "--interface", name, "--channel", "0"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code in (1, 2) and len(lines) == 1, err
    assert lines[0].startswith("error: --interface " + name) or lines[0].startswith(
        "error: argument --interface: " + name), lines[0]


def test_settings_come_from_python_cans_config_file(tmp_path: Path) -> None:
    """~/.canrc's [default] names interface, channel and bitrate for a command given none; the
    command line overrides each; the bus is opened with them (can.Bus's kwargs recorded)."""
    (tmp_path / ".canrc").write_text("[default]\ninterface = pcan\nchannel = PCAN_USBBUS1\n"
                                     "bitrate = 250000\n")
    assert bus_config.resolve(None, None, None) == ("pcan", "PCAN_USBBUS1", {"bitrate": 250000})
    assert bus_config.resolve(None, "PCAN_USBBUS2", 500000) == (
        "pcan", "PCAN_USBBUS2", {"bitrate": 500000})
    assert bus_config.resolve("virtual", None, None) == ("virtual", None, {})


def test_settings_come_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    """CAN_INTERFACE, CAN_CHANNEL, CAN_BITRATE and CAN_CONFIG (JSON) as python-can reads them."""
    monkeypatch.setenv("CAN_INTERFACE", "socketcand")
    monkeypatch.setenv("CAN_CHANNEL", "can0")
    monkeypatch.setenv("CAN_CONFIG", '{"host": "127.0.0.1", "port": 29536}')
    name, chan, opts = bus_config.resolve(None, None, None)
    assert (name, chan) == ("socketcand", "can0") and opts == {"host": "127.0.0.1", "port": 29536}
    monkeypatch.setenv("CAN_INTERFACE", "kvaser")
    monkeypatch.setenv("CAN_BITRATE", "125000")
    assert bus_config.resolve(None, None, None)[2]["bitrate"] == 125000


def test_no_configuration_means_the_commands_default() -> None:
    """Nothing configured: virtual (run) or socketcan vcan0 (rig), as before."""
    assert bus_config.resolve(None, None, None) == ("virtual", None, {})
    assert bus_config.resolve(None, None, None, "socketcan", "vcan0") == ("socketcan", "vcan0", {})


def test_bitrate_reaches_can_bus(monkeypatch: pytest.MonkeyPatch) -> None:
    """open_bus passes the options to can.Bus as python-can takes them."""
    seen: dict[str, Any] = {}

    def fake_bus(**kwargs: Any) -> None:
        seen.update(kwargs)

    monkeypatch.setattr(can, "Bus", fake_bus)
    open_bus("pcan", "PCAN_USBBUS1", bitrate=250000)
    assert seen == {"interface": "pcan", "channel": "PCAN_USBBUS1", "bitrate": 250000}


BAD = [
    (["run", "--interface", "socketcan", "--channel", "vcan0", "--bitrate", "500000"],
     "--bitrate", "ip link"),  # socketcan ignores it: not silently
    (["run", "--bitrate", "500000"], "--bitrate", "bus model"),  # the in-process bus
    (["run", "--bitrate", "5"], "--bitrate", "[10000, 1e+06] bit/s"),
    (["run", "--interface", "pcan", "--channel", ""], "--channel", "must not be empty"),
    (["run", "--interface", "socketcand", "--channel", "can0"], "--interface", "host and port"),
    (["rig", "--interface", "udp_multicast", "--channel", "vcan0"], "--channel", "multicast"),
]


@pytest.mark.parametrize(("argv", "option", "needle"), BAD, ids=[" ".join(a) for a, _, _ in BAD])
def test_bad_bus_settings_are_usage_errors(argv: list[str], option: str, needle: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """One line naming the option and what it accepts, exit 2, before anything opens."""
    assert _code(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: argument {option}") and needle in err, err


def test_unknown_interface_in_the_environment(monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """CAN_INTERFACE naming no interface: one line listing the accepted ones."""
    monkeypatch.setenv("CAN_INTERFACE", "nope")
    assert _code(["run", "--job", "movements"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--interface" in err and "socketcan" in err
