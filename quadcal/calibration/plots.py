"""Report figures of the calibration experiments (PNG through quadcal.record.plots)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from quadcal.record.plots import new_figure, save
from quadcal.robot import LEG_NAMES

if TYPE_CHECKING:
    from quadcal.calibration.com_search import LineSearch
    from quadcal.calibration.com_height import PoseSample
    from quadcal.calibration.foot_fit import FootFit
    from quadcal.calibration.probe import ProbeTrace


def convergence_plot(searches: Sequence["LineSearch"], errors_m: dict[str, list[float]] | None,
                     tolerance_mm: float, path: Path) -> Path:
    """Like thesis Fig. 4.3: error against iteration (with ground truth), and the search interval's width."""
    rows = 2 if errors_m is not None else 1
    fig, axes = new_figure(rows)
    ax_width = axes[-1]
    for search in searches:
        lo, hi = search.bisection.initial_m
        widths = [(hi - lo) / 2 ** k * 1e3 for k in range(1, len(search.probes) + 1)]
        ax_width.semilogy(range(1, len(widths) + 1), widths, "o-", label=f"{search.name} interval")
    ax_width.axhline(tolerance_mm, color="k", ls="--", lw=0.8, label="tolerance")
    ax_width.set_ylabel("x_u − x_l (mm)")
    ax_width.set_xlabel("iteration")
    ax_width.legend()
    if errors_m is not None:
        ax = axes[0]
        for name, err in errors_m.items():
            style = "s-k" if name == "planar" else "o-"
            label = "planar CoM error" if name == "planar" else f"{name} line"
            ax.semilogy(range(1, len(err) + 1), np.maximum(np.asarray(err) * 1e3, 1e-3), style, label=label)
        ax.axhline(1.0, color="r", ls=":", lw=0.8, label="1 mm")
        ax.set_ylabel("error vs ground truth (mm)")
        ax.legend()
    return save(fig, path)


def tilt_plot(traces: Sequence["ProbeTrace"], path: Path) -> Path:
    """Tilt toward each probe's line normal against the time since lift-off began."""
    fig, (ax,) = new_figure(1, row_height_in=3.5)
    colours: dict[str, str] = {}
    for trace in traces:
        first = trace.line not in colours
        colour = colours.setdefault(trace.line, f"C{len(colours)}")
        ax.plot(trace.t_s, np.degrees(trace.tilt_rad), color=colour, lw=0.9, label=trace.line if first else None)
    ax.set_xlabel("time since lift-off began (s)")
    ax.set_ylabel("tilt toward +n (deg)")
    ax.legend()
    return save(fig, path)


def height_plot(poses: Sequence["PoseSample"], offset_m: np.ndarray, path: Path) -> Path:
    """CoP shift against the lever [R_t e_z]_xy, with the fitted slope δ_z."""
    fig, (ax,) = new_figure(1, row_height_in=3.5)
    for axis, label in ((0, "x (pitch)"), (1, "y (roll)")):
        lever = np.array([p.r_tilt[axis, 2] for p in poses])
        shift = np.array([p.cop_m[axis] - p.com_nominal_m[axis] - p.r_tilt[axis, 0:2] @ offset_m[0:2]
                          for p in poses])
        ax.plot(lever, (shift - shift.mean()) * 1e3, "o", label=f"CoP shift {label}")
    span = np.linspace(-0.3, 0.3, 3)
    ax.plot(span, offset_m[2] * span * 1e3, "k--", lw=0.8, label=f"δ_z = {offset_m[2] * 1e3:.1f} mm")
    ax.set_xlabel("[R_t e_z]_xy  (≈ sin of the tilt)")
    ax.set_ylabel("CoP shift, centred (mm)")
    ax.legend()
    return save(fig, path)


def balance_plot(log: dict[str, list[float]], path: Path) -> Path:
    """Two-leg balance: angle from the believed balance point, wheel momentum and torque."""
    fig, (ax1, ax2) = new_figure(2)
    t = np.asarray(log["t"])
    ax1.plot(t, np.degrees(log["theta_err"]))
    ax1.set_ylabel("θ − θ_eq (deg)")
    ax2.plot(t, log["momentum"], label="wheel momentum (N·m·s)")
    ax2.plot(t, log["torque"], label="torque on the body (N·m)")
    ax2.set_xlabel("time since the lift began (s)")
    ax2.legend()
    return save(fig, path)


def excitation_plot(fits: dict[str, dict], path: Path) -> Path:
    """Per axis: the torque about the CoM (legs' momentum rate removed) and the eq. 4.2 fits of both methods."""
    from quadcal.calibration.inertia_fit import METHODS, fitted_curves

    fig, axes = new_figure(len(fits), row_height_in=2.4)
    for ax, (axis, fit) in zip(axes, fits.items()):
        segments = fit["segments"]
        for k, method in enumerate(METHODS):
            for n, (t, target, model) in enumerate(fitted_curves(segments, method)):
                t_rel = t - segments[0].t_s[0]
                if k == 0:
                    ax.plot(t_rel, target, ".", ms=2, color="0.5", label="measured" if n == 0 else None)
                ax.plot(t_rel, model, lw=1.0, color=f"C{k}",
                        label=f"{method}: I={fit[method].inertia_kgm2:.4f} kg·m²" if n == 0 else None)
        ax.set_ylabel(f"τ_{axis} (N·m)")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time from the first fitted sample (s)")
    return save(fig, path)


def foot_fit_plot(fit: "FootFit", path: Path) -> Path:
    """Each foot's raw reading against its load from the statics, and its fitted line."""
    fig, axes = new_figure(1)
    ax = axes[0]
    for name, (loads, reads), o, k in zip(LEG_NAMES, fit.points, fit.offset_raw,
                                          fit.scale_raw_per_n):
        line = ax.plot(loads, reads, "o", label=f"{name}: {k:.3f} raw/N, offset {o:+.1f}")[0]
        f = np.linspace(0.0, loads.max(), 2)
        ax.plot(f, o + k * f, "-", color=line.get_color(), lw=0.8)
    ax.set_xlabel("load from the stance's statics (N)")
    ax.set_ylabel("raw reading")
    ax.legend()
    return save(fig, path)
