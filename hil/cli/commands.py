"""The subcommands: each one's module and one-line help, so that a process imports only the
module of the command it runs (``python -m hil rig`` in the CI's VM, where Python starts ~20x
slower, does not load the report, the studies or SciPy's statistics)."""

from __future__ import annotations

#: command -> (module under hil.cli, one-line help), in the order ``python -m hil --help`` lists them
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("run_cmd", "run rig and master (Table 5.5 movements, Table 5.6)"),
    "rig": ("rig_cmd", "run the emulated axes + plant alone, for a master in another process"),
    "study": ("study_cmd", "simulation studies of chapters 3 and 4"),
    "conformance": ("conformance_cmd",
                    "check a node against the protocol (SPEC.md): CiA 301, CiA 402, timing"),
    "scenarios": ("scenarios_cmd", "list the fault scenarios (run one: run --scenario PATH)"),
    "bench": ("bench_cmd", "real-time factors and per-part costs"),
    "campaign": ("campaign_cmd", "run a grid of seeded runs on every core or a Dask cluster"),
    "inject": ("inject_cmd", "inject a fault into a running `rig --control` (scenario fault kinds)"),
    "clear": ("clear_cmd", "end every fault injected into a running `rig --control`"),
    "state": ("state_cmd", "show a running `rig --control`'s injected faults and their times"),
    "view": ("view_cmd", "live web view of a CAN log replayed (of a run: run --view, rig --view)"),
}


def help_of(command: str) -> str:
    return COMMANDS[command][1]
