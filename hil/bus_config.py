"""Which CAN bus a command opens, as python-can users configure it: ``--interface``, ``--channel``,
``--bitrate`` on the command line, else python-can's own configuration (``can.util.load_config``:
the environment's ``CAN_INTERFACE``, ``CAN_CHANNEL``, ``CAN_BITRATE``, ``CAN_CONFIG``, and the files
``~/.canrc``, ``~/.can``, ``/etc/can.conf``, ``can.ini``), and what each of python-can's interfaces
(``can.interfaces.VALID_INTERFACES``) needs before a bus is opened.

:func:`resolve` turns the three options into ``(interface, channel, options)``, ``options`` being
whatever else python-can's configuration gave (``bitrate``, ``host``, ``port``, ...), for
``can.Bus(interface, channel, **options)``; a missing or ignored setting is a :class:`BusSettingError`
naming the option and what the interface accepts, before any work starts.
"""

from __future__ import annotations

import ipaddress
from typing import Any

import can

#: interfaces that take no bitrate from python-can (the kernel, the network or our model sets it)
NO_BITRATE: dict[str, str] = {
    "virtual": "the in-process bus is the 1 Mbit/s bus model of hil/canbus",
    "socketcan": "SocketCAN sets it on the link: sudo ip link set CHANNEL type can bitrate N",
    "udp_multicast": "a UDP multicast bus has no bitrate",
    "socketcand": "socketcand's daemon sets it on its host",
}

#: an example channel per interface, for the message that asks for one
CHANNEL_EXAMPLES: dict[str, str] = {
    "socketcan": "vcan0", "pcan": "PCAN_USBBUS1", "kvaser": "0", "vector": "0", "ixxat": "0",
    "slcan": "/dev/ttyACM0", "serial": "/dev/ttyUSB0", "robotell": "/dev/ttyUSB0",
    "seeedstudio": "/dev/ttyUSB0", "cantact": "0", "gs_usb": "0", "nican": "CAN0", "iscan": "0",
    "neovi": "1", "systec": "0", "neousys": "0", "usb2can": "ED000200", "socketcand": "can0",
    "udp_multicast": "239.74.163.2", "etas": "ETAS://ETAS-BOA", "nixnet": "CAN1",
    "canalystii": "0", "kvaser_linlib": "0",
}

#: extra settings an interface needs, and where python-can takes them from
REQUIRED: dict[str, tuple[str, ...]] = {"socketcand": ("host", "port")}


class BusSettingError(ValueError):
    """A bus setting that cannot work: ``option`` (e.g. ``--channel``) and the message."""

    def __init__(self, option: str, message: str) -> None:
        super().__init__(f"{option}: {message}")
        self.option = option
        self.message = message


def interfaces() -> list[str]:
    """python-can's interface names."""
    return sorted(can.interfaces.VALID_INTERFACES)


def resolve(interface: str | None, channel: str | None, bitrate: int | None,
            default_interface: str = "virtual", default_channel: str | None = None
            ) -> tuple[str, str | None, dict[str, Any]]:
    """``(interface, channel, options)`` for ``can.Bus``.

    Without ``--interface``, python-can's configuration names it (else ``default_interface``).
    ``virtual`` is our in-process bus and takes nothing from python-can's configuration; every
    other interface takes from it what the command line does not give (``load_config``'s order:
    the given values, then the environment, then the files)."""
    if channel is not None and not channel.strip():
        raise BusSettingError("--channel", "must not be empty (give a channel name, e.g. vcan0)")
    given: dict[str, Any] = {k: v for k, v in (("interface", interface), ("channel", channel),
                                               ("bitrate", bitrate)) if v is not None}
    if given.get("interface") == "virtual":
        cfg: dict[str, Any] = dict(given)
    else:
        try:
            cfg = dict(can.util.load_config(config=dict(given)))
        except can.CanInterfaceNotImplementedError as exc:
            if '"None"' not in str(exc):  # a name python-can does not know
                raise BusSettingError("--interface", f"python-can's configuration "
                                      f"(CAN_INTERFACE, ~/.canrc): {exc}; accepted: "
                                      f"{', '.join(interfaces())}") from None
            cfg = dict(given)  # no interface anywhere: this command's default
        except Exception as exc:  # a bad CAN_CONFIG (JSON), an unreadable file, ...
            raise BusSettingError("--interface", f"python-can's configuration (CAN_CONFIG, "
                                  f"~/.canrc): {type(exc).__name__}: {exc}") from None
    name = str(cfg.pop("interface", None) or default_interface)
    chan = cfg.pop("channel", None)
    if chan is None and "interface" not in given and name == default_interface:
        chan = default_channel
    chan = None if chan is None else str(chan)
    if bitrate is None and name in NO_BITRATE:
        cfg.pop("bitrate", None)  # from a config file, where python-can ignores it too
    check(name, chan, cfg)
    return name, chan, cfg


def check(interface: str, channel: str | None, options: dict[str, Any]) -> None:
    """What ``interface`` needs: a known name, a channel (all but ``virtual``), the settings in
    :data:`REQUIRED`, a multicast group for ``udp_multicast``, no bitrate where it is ignored."""
    if interface not in can.interfaces.VALID_INTERFACES:
        raise BusSettingError("--interface", f"unknown interface {interface!r}; accepted: "
                              f"{', '.join(interfaces())}")
    if options.get("bitrate") is not None and interface in NO_BITRATE:
        raise BusSettingError("--bitrate", f"not with --interface {interface} ("
                              f"{NO_BITRATE[interface]})")
    if interface == "virtual":
        return
    if channel is None:
        eg = CHANNEL_EXAMPLES.get(interface, "0")
        raise BusSettingError("--channel", f"--interface {interface} needs a channel (e.g. "
                              f"--channel {eg}; or CAN_CHANNEL, or channel in python-can's "
                              "config file ~/.canrc)")
    missing = [k for k in REQUIRED.get(interface, ()) if options.get(k) in (None, "")]
    if missing:
        keys = " and ".join(missing)
        raise BusSettingError("--interface", f"{interface} needs {keys}: set them in python-can's "
                              f"config file (~/.canrc, [default]: {', '.join(f'{k} = ...' for k in missing)})"
                              f" or in CAN_CONFIG (JSON)")
    if interface == "udp_multicast":
        try:
            ok = ipaddress.ip_address(channel).is_multicast
        except ValueError:
            ok = False
        if not ok:
            raise BusSettingError("--channel", f"--interface udp_multicast needs a multicast group "
                                  f"address (e.g. 239.74.163.2), got {channel!r}")
