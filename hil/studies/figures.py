"""Figures for docs/reproduction.md (matplotlib, no screen needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hil.studies.identify import IdentifyConfig, IdentifyResult, identify  # noqa: E402
from master.filters import differentiator_taps, frequency_response  # noqa: E402


def filter_response(path: Path, fs_hz: float = 200.0) -> None:
    """Fig 3.7: the Eq 3-30 differentiator against jω."""
    f = np.linspace(0, fs_hz / 2, 500)
    H = frequency_response(differentiator_taps(fs_hz), fs_hz, f)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(f, np.abs(H), label="Eq 3-30, N = 61, Kaiser β = 4, f_c = 30 Hz")
    ax.plot(f, 2 * np.pi * f, "--", label="ideal jω")
    ax.set_ylim(0, 2 * np.pi * 45)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|H| [1/s]")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def stepwise(path: Path, res: IdentifyResult, title: str) -> None:
    """Figs 3.1/3.3/3.8: RLS estimates sample by sample, as a fraction of the truth."""
    true = res.config.theta.as_array()
    fig, axes = plt.subplots(1, 5, figsize=(14, 3.2), sharex=True)
    for name, hist in res.stepwise.items():
        for j, ax in enumerate(axes):
            ax.plot(hist[:, j] / true[j], label=name, lw=1)
    for j, ax in enumerate(axes):
        ax.set_title(f"Θ{j + 1} / true")
        ax.set_ylim(0.5, 1.5)
        ax.set_xlabel("sample")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def energy_profiles(path: Path) -> None:
    """Figs 3.5/3.6: the total-energy profile (Eq 3-22) per excitation type and posture."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.5))
    for kind in ("I", "II", "III", "IV"):
        axes[0].plot(identify(IdentifyConfig(excitation=kind, structures=("SC",))).energy,
                     label=f"type {kind}")
    for posture in ("A", "B", "C"):
        axes[1].plot(identify(IdentifyConfig(posture=posture, structures=("SC",))).energy,
                     label=f"posture {posture}")
    for ax, t in zip(axes, ("excitation types (posture A)", "initial postures (type I)")):
        ax.set_title(t)
        ax.set_xlabel("sample")
        ax.set_ylabel("Σ U ΔA [counts rad]")
        ax.legend()
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_all(folder: Path) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    filter_response(folder / "filter_response.png")
    stepwise(folder / "stepwise_measurement_noise.png", identify(IdentifyConfig(noise="measurement")),
             "RLS, measurement noise (Table 3.10), type I")
    stepwise(folder / "stepwise_position_only.png",
             identify(IdentifyConfig(noise="position", horizon=20)),
             "RLS, position-only data through Eq 3-30, type I")
    energy_profiles(folder / "energy_profile.png")
    return ["filter_response.png", "stepwise_measurement_noise.png", "stepwise_position_only.png",
            "energy_profile.png"]
