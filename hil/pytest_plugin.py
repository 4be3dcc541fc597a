"""pytest plugin: the emulated IC DDR axes as fixtures, for testing your own CANopen master.

Installed with the package (entry point ``pytest11``: ``icddr = "hil.pytest_plugin"``), so any
test suite in an environment with ``icddr-hil`` gets:

* ``icddr_served``: the axes served on the wall clock in a background thread (:func:`hil.serve`)
  on a fresh python-can ``virtual`` channel; connect any master to ``.interface`` /
  ``.channel`` (python-canopen: ``network.connect(interface=..., channel=...)``), describe the
  nodes with ``.eds``. ``.call(fn)`` runs ``fn(rig)`` in the rig's thread (to read its state or
  assert the external shutdown input), ``.node_ids`` are the axes' node ids.
* ``icddr_rig``: a lockstep rig and a bus to it: nothing moves until the test calls
  ``.advance(seconds)``, which runs the axes and the plant that much virtual time and delivers
  what the test sent before; the answers are then on ``.bus`` (a python-can bus). Same inputs
  and seed, byte-identical frames.

Options (command line, or ``addopts`` in the user's pytest configuration):

* ``--icddr-seed N``: the rig's seed (default 0);
* ``--icddr-robot NAME``: the robot, ``design`` (Table 3.1; default) or ``as-built`` (chapter 5);
* ``--icddr-profile NAME``: the axes' device profile, the names ``hil.serve(profile=...)`` takes
  (``icddr``, the default; others where the installed version has them).

Example (a master written with python-canopen; README "Testing your own master")::

    def test_my_master_enables_axis_1(icddr_served):
        network = canopen.Network()
        network.connect(interface=icddr_served.interface, channel=icddr_served.channel)
        heartbeat = network.send_periodic(0x77F, b"\\x05", 0.1)   # the master's heartbeat
        node = canopen.BaseNode402(1, icddr_served.eds)
        network.add_node(node)
        ...
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import pytest

if TYPE_CHECKING:  # the emulator is imported by the fixtures, not when pytest loads the plugin
    import can

    import hil
    from hil.physical import RigParams
    from hil.rig import Rig

T = TypeVar("T")
DEFAULT_PROFILE = "icddr"
DEFAULT_ROBOT = "design"
#: How long ``icddr_served`` waits for the rig to be in step with the wall clock [s of wall time].
STARTUP_TIMEOUT_S = 60.0
#: ``icddr_served`` yields once the served rig has run this far: past the axes' boot-up and the
#: first, slow steps [s of virtual time]
READY_S = 0.1


def profiles() -> tuple[str, ...]:
    """The device profiles this installation's rig takes (``icddr`` where it has no choice)."""
    import hil

    if "profile" not in inspect.signature(hil.serve).parameters:
        return (DEFAULT_PROFILE,)
    from protocol import dictionary

    return tuple(getattr(dictionary, "PROFILES", (DEFAULT_PROFILE,)))


def _profile_kw(profile: str) -> dict[str, Any]:
    """``profile=`` for Rig / hil.serve where they take it (only the default otherwise)."""
    return {} if profiles() == (DEFAULT_PROFILE,) else {"profile": profile}


def eds_path(profile: str) -> str:
    """The EDS shipped for ``profile`` (``protocol/<profile>_axis.eds``)."""
    import protocol

    return str(Path(protocol.__file__).resolve().parent / f"{profile}_axis.eds")


@dataclass(frozen=True)
class IcddrOptions:
    """The plugin's options as the test session got them."""

    profile: str
    seed: int
    robot: str

    def params(self) -> RigParams:
        from hil.physical import ROBOTS

        return ROBOTS[self.robot]()


#: The distribution's top-level packages: the emulator, not the plugin's test code.
_EMULATOR_PACKAGES = ("protocol", "axis_fw", "master", "hil")


def _rewrite_no_emulator_module(pluginmanager: pytest.PytestPluginManager) -> None:
    """Keep pytest's assertion rewriting off the emulator's own modules.

    For a ``pytest11`` plugin pytest marks every top-level package of its distribution for
    rewriting (``_pytest.config``'s ``_mark_plugins_for_rewrite``): here the whole emulator, whose
    ``assert`` statements are internal checks, not test assertions. Rewriting is an extra AST pass
    per module at its import, and where no bytecode is written (``PYTHONDONTWRITEBYTECODE``) it is
    paid again in every pytest process (about 3 s of each start here). This module, the plugin,
    is imported (and rewritten) before this runs; the emulator's modules are imported as Python
    imports them. pytest has no public call to unmark a name: its hook's set of marked names is
    narrowed where it has one (any other hook: nothing done).
    """
    hook = getattr(pluginmanager, "rewrite_hook", None)
    marked = getattr(hook, "_must_rewrite", None)
    if isinstance(marked, set) and marked.intersection(_EMULATOR_PACKAGES):
        marked.difference_update(_EMULATOR_PACKAGES)
        cache = getattr(hook, "_marked_for_rewrite_cache", None)
        if isinstance(cache, dict):
            cache.clear()


def pytest_addoption(parser: pytest.Parser, pluginmanager: pytest.PytestPluginManager) -> None:
    _rewrite_no_emulator_module(pluginmanager)
    group = parser.getgroup("icddr", "IC DDR HIL emulator (icddr_rig, icddr_served fixtures)")
    group.addoption("--icddr-profile", default=DEFAULT_PROFILE, metavar="NAME",
                    help=f"device profile of the emulated axes: {DEFAULT_PROFILE}, or another "
                    f"that hil.serve(profile=...) takes (default {DEFAULT_PROFILE})")
    group.addoption("--icddr-seed", default="0", metavar="N",
                    help="seed of the emulated rig, an integer in [0, 2**32-1] (default 0)")
    group.addoption("--icddr-robot", default=DEFAULT_ROBOT, metavar="NAME",
                    help="robot of the emulated rig: design (Table 3.1) or as-built (chapter 5) "
                    f"(default {DEFAULT_ROBOT})")


def pytest_configure(config: pytest.Config) -> None:
    """Check the options before any test runs: a bad one is one usage error naming it (the
    emulator is imported only for a value other than the default)."""
    profile = config.getoption("--icddr-profile")
    if profile != DEFAULT_PROFILE and profile not in profiles():
        raise pytest.UsageError(f"--icddr-profile: got {profile!r}; accepted: {', '.join(profiles())}")
    robot = config.getoption("--icddr-robot")
    if robot != DEFAULT_ROBOT:
        from hil.physical import ROBOTS

        if robot not in ROBOTS:
            raise pytest.UsageError(f"--icddr-robot: got {robot!r}; accepted: {', '.join(ROBOTS)}")
    seed = str(config.getoption("--icddr-seed"))
    if not seed.isdigit() or int(seed) >= 2**32:
        raise pytest.UsageError(f"--icddr-seed: got {seed!r}; accepted: an integer in [0, 2**32-1]")


@pytest.fixture(scope="session")
def icddr_options(pytestconfig: pytest.Config) -> IcddrOptions:
    """The ``--icddr-profile``, ``--icddr-seed`` and ``--icddr-robot`` of this session."""
    return IcddrOptions(pytestconfig.getoption("--icddr-profile"),
                        int(pytestconfig.getoption("--icddr-seed")),
                        pytestconfig.getoption("--icddr-robot"))


@dataclass
class IcddrServed:
    """The axes served on the wall clock (``icddr_served``)."""

    served: hil.Served  #: the handle :func:`hil.serve` gave
    interface: str  #: python-can interface to connect a master to
    channel: str  #: and its channel
    eds: str  #: the EDS of the axes' profile
    options: IcddrOptions

    @property
    def node_ids(self) -> tuple[int, ...]:
        return self.served.rig.node_ids

    @property
    def time_s(self) -> float:
        """The rig's virtual time [s]."""
        return self.served.time_s

    def call(self, fn: Callable[[Rig], T], timeout_s: float = 10.0) -> T:
        """Run ``fn(rig)`` in the rig's thread between two chunks; its result."""
        return self.served.call(fn, timeout_s)


@pytest.fixture
def icddr_served(icddr_options: IcddrOptions) -> Iterator[IcddrServed]:
    """The emulated axes 1 and 2 on a fresh virtual channel, paced to the wall clock."""
    import hil
    from hil.buses import fresh_virtual_channel

    channel = fresh_virtual_channel()
    o = icddr_options
    start = time.monotonic()
    with hil.serve("virtual", channel, seed=o.seed, params=o.params(),
                   **_profile_kw(o.profile)) as served:
        # The rig's first steps can be slow (compilation, caches): the test starts once the rig
        # has run past them, in step with the wall clock (hil.serve lets its clock slip when late).
        while served.time_s < READY_S:
            if time.monotonic() - start > STARTUP_TIMEOUT_S or served.error is not None:
                raise RuntimeError(f"icddr_served: the rig did not run {READY_S:g} s within "
                                   f"{STARTUP_TIMEOUT_S:g} s ({served.error or 'too slow'})")
            time.sleep(0.01)
        yield IcddrServed(served, "virtual", channel, eds_path(o.profile), o)


@dataclass
class IcddrRig:
    """A lockstep rig and a bus to it (``icddr_rig``): virtual time moves only by :meth:`advance`."""

    rig: Rig
    bus: can.BusABC  #: the test's bus: send requests on it, read the axes' answers from it
    interface: str
    channel: str
    eds: str
    options: IcddrOptions

    @property
    def node_ids(self) -> tuple[int, ...]:
        return self.rig.node_ids

    @property
    def time_s(self) -> float:
        """Virtual time [s]."""
        return self.rig.time_s

    def advance(self, seconds: float) -> None:
        """Run the axes and plant ``seconds`` of virtual time; frames sent before are delivered."""
        if not seconds >= 0:
            raise ValueError(f"seconds must be >= 0, got {seconds}")
        from protocol.timing import TICK_HZ

        self.rig.advance_to(self.rig.now + int(round(seconds * TICK_HZ)))

    def received(self) -> list[can.Message]:
        """Every frame waiting on the test's bus, oldest first."""
        out = []
        while (msg := self.bus.recv(0)) is not None:
            out.append(msg)
        return out


@pytest.fixture
def icddr_rig(icddr_options: IcddrOptions) -> Iterator[IcddrRig]:
    """The emulated axes 1 and 2 in lockstep with the test, on a fresh virtual channel."""
    import can

    from hil.buses import fresh_virtual_channel, node_buses
    from hil.rig import Rig

    channel = fresh_virtual_channel()
    o = icddr_options
    with node_buses("virtual", channel, 2) as buses:
        bus = can.Bus(interface="virtual", channel=channel)
        try:
            rig = Rig(buses, o.params(), seed=o.seed, **_profile_kw(o.profile))
            yield IcddrRig(rig, bus, "virtual", channel, eds_path(o.profile), o)
        finally:
            bus.shutdown()
