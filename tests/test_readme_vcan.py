"""The README's vcan0 commands are the ones the CI's VM runs (.ci/vm/two-process.sh)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_vcan_section_is_what_the_vm_runs() -> None:
    script = (ROOT / ".ci" / "vm" / "two-process.sh").read_text().splitlines()
    body = script[script.index("# BEGIN README") + 1:script.index("# END README")]
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Rig and master as separate processes on vcan0"):]
    block = "\n".join("    " + line for line in body)
    assert block + "\n" in section, "the README's block differs from .ci/vm/two-process.sh"


def test_ci_runs_the_block_in_two_parts_that_make_it_whole(tmp_path: Path) -> None:
    """.ci/run runs the README's block in two VMs: the lockstep pairs beside the host's tests
    (.ci/vm/lockstep-pairs.sh), the real-time pair once the host is quiet (.ci/vm/rt-pair.sh).
    The two scripts' lines, in that order, are the whole block, word for word."""
    import os
    import subprocess

    script = (ROOT / ".ci" / "vm" / "two-process.sh").read_text().splitlines()
    body = script[script.index("# BEGIN README") + 1:script.index("# END README")]
    env = dict(os.environ, VM_OUT=str(tmp_path), ICDDR_VM_PRINT_LINES="1")
    parts = [subprocess.run(["sh", f".ci/vm/{name}"], cwd=ROOT, env=env, capture_output=True,
                            text=True, check=True).stdout.splitlines()
             for name in ("lockstep-pairs.sh", "rt-pair.sh")]
    assert parts[0] and parts[1] and parts[0] + parts[1] == body
    assert all("--time-scale" not in line for line in parts[0])
    assert "--time-scale" in parts[1][0]
