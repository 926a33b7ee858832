"""PNG figures for the characterisation (matplotlib, headless Agg backend)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sma_mujoco.io import atomic_path  # noqa: E402


def save_png(fig, path: Path, **savefig) -> Path:
    """Write ``fig`` as a 110 dpi PNG, atomically (:func:`sma_mujoco.io.atomic_path`), and close it;
    ``savefig``: further ``Figure.savefig`` options."""
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=110, format="png", **savefig)
    finally:
        plt.close(fig)
    return Path(path)


def _save(fig, path: Path) -> Path:
    return save_png(fig, path, bbox_inches="tight")


def _label(ax, xlabel: str, ylabel: str, title: str) -> None:
    """Axis labels, title, a light grid and the legend of a one-axes figure."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()


def transients(series: dict, out_dir: Path) -> Path:
    """TC1/TC2: strain and wire temperature vs time for each heating current."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ma, rec in sorted(series.items()):
        ax1.plot(rec["t"], rec["strain"] * 100, label=f"{ma} mA")
        ax2.plot(rec["t"], rec["temp_c"], label=f"{ma} mA")
    ax1.set_ylabel("contraction strain [%]")
    ax2.set_ylabel("wire temperature [°C]")
    ax2.set_xlabel("time [s] (current on at 0 s, off at 30 s)")
    ax1.legend(ncol=3, fontsize=8)
    ax1.set_title("TC1/TC2: 8 × 150 µm heating from cold, then natural cooling")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    return _save(fig, out_dir / "tc1_tc2_transients.png")


def hysteresis(major: dict, minor: list, out_dir: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6, 4.5))
    h = list(zip(*major["heating"]))
    c = list(zip(*major["cooling"]))
    ax.plot(h[0], h[1], "o-", color="tab:red", label="heating (major)")
    ax.plot(c[0], c[1], "s-", color="tab:blue", label="cooling (major)")
    for k, loop in enumerate(minor):
        x, y = zip(*loop)
        ax.plot(x, y, ".--", color="tab:gray", label="minor loops" if k == 0 else None)
    _label(ax, "current [mA]", "steady-state strain [%]", "MC6: current → strain hysteresis, 8 × 150 µm")
    return _save(fig, out_dir / "mc6_hysteresis.png")


def h_curve(rows: list, out_dir: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6, 4))
    dt = [r["dt_k"] for r in rows]
    ax.plot(dt, [r["h_experimental"] for r in rows], "o-", label="experimental (Eq. 5-7 on the simulated rig)")
    ax.plot(dt, [r["h_analytical"] for r in rows], "s--", label="analytical thin cylinder (Eq. 5-3…5-6)")
    _label(ax, "ΔT = T_ss − T∞ [K]", "h [W/(m²·K)]", "C1: convection coefficient, one 150 µm wire")
    return _save(fig, out_dir / "c1_h_vs_dt.png")


def grip_cycle(trace, cycle, title: str, path: Path) -> Path:
    """One grip cycle: joint angles (desired vs actual), bundle strains vs references,
    wire temperatures and currents over time, phases shaded."""
    names = ("MCP", "PIP", "DIP")
    colors = ("tab:blue", "tab:orange", "tab:green")
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    t = trace.t
    for k in range(3):
        axes[0].plot(t, trace.q_ref_deg[:, k], "--", color=colors[k])
        axes[0].plot(t, trace.q_deg[:, k], color=colors[k], label=names[k])
        axes[1].plot(t, trace.strain_ref_pct[:, k], "--", color=colors[k])
        axes[1].plot(t, trace.strain_pct[:, k], color=colors[k], label=names[k])
        axes[2].plot(t, trace.temp_c[:, k], color=colors[k], label=names[k])
        axes[3].plot(t, trace.current_a[:, k] * 1000, color=colors[k], label=names[k])
    axes[0].set_ylabel("joint angle [°]\n(-- desired)")
    axes[1].set_ylabel("bundle strain [%]\n(-- reference)")
    axes[2].set_ylabel("wire temp. [°C]")
    axes[3].set_ylabel("current [mA]")
    axes[3].set_xlabel("time [s]")
    b = cycle.boundaries_s
    for ax in axes:
        ax.grid(alpha=0.3)
        for x0, x1, c in ((b[1], b[2], "tab:red"), (b[3], b[4], "tab:blue")):
            ax.axvspan(x0, x1, color=c, alpha=0.06)
    axes[0].legend(ncol=3, fontsize=8)
    axes[0].set_title(f"grip cycle: {title}  (red: forming, blue: release)")
    return _save(fig, Path(path))
