"""The pytest plugin (``hil/pytest_plugin.py``), used as a user uses it: a test file in a folder
outside the repository, run by pytest in a subprocess there, with the plugin found through the
package's ``pytest11`` entry point (no conftest, no import of the emulator in the test file).

The reference for commissioning is the plant: the RotOffset the axis must find is the one its rotor
alignment implies (``hil.scenario.factory_rot_offsets``), which python-canopen reads back.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from hil.physical import RigParams
from hil.scenario import factory_rot_offsets

ROOT = Path(__file__).resolve().parents[1]
WALL_TIMEOUT_S = 600  #: generous: a subprocess pytest with a wall-clock rig on a loaded machine

COMMISSIONING = '''
import time

import canopen


def test_commission_axis_1(icddr_served):
    """My master commissions axis 1 (mode -2, appendix B) with python-canopen's BaseNode402."""
    network = canopen.Network()
    network.connect(interface=icddr_served.interface, channel=icddr_served.channel)
    network.send_periodic(0x77F, b"\\x05", 0.1)  # my master's heartbeat (0x1016 watches it)
    node = canopen.BaseNode402(1, icddr_served.eds)
    network.add_node(node)
    node.sdo.RESPONSE_TIMEOUT = 5.0  # wall-clock waits: generous, for a busy machine
    node.TIMEOUT_SWITCH_STATE_SINGLE = node.TIMEOUT_SWITCH_STATE_FINAL = 10.0
    node.TIMEOUT_CHECK_TPDO = 5.0
    node.nmt.state = "PRE-OPERATIONAL"
    node.setup_402_state_machine()
    node.sdo["Modes of operation"].raw = -2  # RotOffset commissioning
    node.nmt.state = "OPERATIONAL"
    network.sync.start(0.01)
    node.tpdo[1].wait_for_reception(5.0)
    node.state = "OPERATION ENABLED"
    deadline = time.monotonic() + 60.0
    while not node.statusword & 0x1000:  # bit 12: commissioning done
        assert time.monotonic() < deadline, f"statusword 0x{node.statusword:04X}"
        node.tpdo[1].wait_for_reception(5.0)
    assert node.statusword & 0x0100 and not node.statusword & 0x2000  # offset known, no error
    print("ROT_OFFSET", node.sdo["RotOffset"].raw, "overruns", icddr_served.served.overruns)
    node.state = "SWITCH ON DISABLED"
    assert node.state == "SWITCH ON DISABLED"
    network.sync.stop()
    network.disconnect()
'''

LOCKSTEP = '''
def test_lockstep_sdo_and_options(icddr_rig, icddr_options):
    """An expedited SDO upload of 0x1000 on the lockstep bus: no answer before advance(), the
    CiA 301 bytes after; the options are the command line's."""
    import can

    icddr_rig.bus.send(can.Message(arbitration_id=0x601, data=bytes.fromhex("4000100000000000"),
                                   is_extended_id=False))
    assert [m for m in icddr_rig.received() if m.arbitration_id == 0x581] == []
    icddr_rig.advance(0.01)
    answers = [bytes(m.data) for m in icddr_rig.received() if m.arbitration_id == 0x581]
    assert answers == [bytes.fromhex("4300100092010200")]
    assert icddr_rig.time_s == 0.01 and icddr_rig.node_ids == (1, 2)
    print("OPTIONS", icddr_options.seed, icddr_options.robot, icddr_options.profile)
'''


def run_user_tests(folder: Path, files: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    """Write the user's test files in ``folder`` (outside the repository) and run pytest there."""
    assert ROOT not in folder.resolve().parents
    for name, text in files.items():
        (folder / name).write_text(text)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", *args],
                          cwd=folder, capture_output=True, text=True, timeout=WALL_TIMEOUT_S)


def readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    block = text.split("<!-- plugin-example -->\n")[1].split("<!-- /plugin-example -->")[0]
    return "\n".join(line[4:] for line in block.splitlines()) + "\n"


def test_a_users_master_commissions_an_axis(tmp_path: Path) -> None:
    """Acceptance 2: a user's test file, only the documented fixtures, commissions axis 1 with
    python-canopen's BaseNode402 and passes; the RotOffset found is the plant's."""
    r = run_user_tests(tmp_path, {"test_my_master.py": COMMISSIONING})
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 passed" in r.stdout
    found = int(re.search(r"ROT_OFFSET (\d+)", r.stdout).group(1))  # type: ignore[union-attr]
    assert found == factory_rot_offsets(RigParams.design())[0]


def test_readme_example_and_lockstep_rig_with_options(tmp_path: Path) -> None:
    """The README's example passes as written, and icddr_rig is lockstep, both under
    --icddr-seed 3 --icddr-robot as-built, which icddr_options reports."""
    r = run_user_tests(tmp_path, {"test_readme.py": readme_example(), "test_lockstep.py": LOCKSTEP},
                       "--icddr-seed", "3", "--icddr-robot", "as-built")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 passed" in r.stdout and "OPTIONS 3 as-built icddr" in r.stdout


def test_bad_options_are_usage_errors(tmp_path: Path) -> None:
    """--icddr-robot, --icddr-seed or --icddr-profile outside what they accept: pytest stops with a
    usage error naming the option and the values it takes (exit code 4), before any test."""
    for args, needle in ((["--icddr-robot", "nope"], "--icddr-robot: got 'nope'; accepted: as-built, design"),
                         (["--icddr-seed", "-1"], "--icddr-seed: got '-1'; accepted: an integer"),
                         (["--icddr-profile", "cia999"], "--icddr-profile: got 'cia999'; accepted: icddr")):
        r = run_user_tests(tmp_path, {"test_lockstep.py": LOCKSTEP}, *args)
        assert r.returncode == 4 and needle in r.stderr, r.stdout + r.stderr


def test_the_emulator_is_imported_without_assertion_rewriting(pytestconfig: pytest.Config) -> None:
    """This pytest process found the plugin by its ``pytest11`` entry point (the package's
    metadata), for which pytest marks every package of the distribution for assertion rewriting:
    the plugin takes the emulator's packages off that list, so their modules are loaded by
    Python's own loader (no AST pass per import, paid in every process where no bytecode is
    written), while the plugin module itself was rewritten as pytest's plugins are."""
    from _pytest.assertion.rewrite import AssertionRewritingHook

    import hil.pytest_plugin
    import hil.rig
    import master.master

    if pytestconfig.getoption("assertmode") != "rewrite":
        pytest.skip("assertion rewriting is off in this session (--assert=plain)")
    assert pytestconfig.pluginmanager.has_plugin("icddr")
    assert isinstance(hil.pytest_plugin.__loader__, AssertionRewritingHook)
    for mod in (hil.rig, master.master):
        assert not isinstance(mod.__loader__, AssertionRewritingHook), mod.__name__
