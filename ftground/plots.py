"""Plots of flight logs (matplotlib, written to PNG): FDI residuals and attitude around a failure.

Time is shown relative to the first injected fault (t = 0 s), as in the paper's
Figs. 3 and 5; a log without a fault is shown from its start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ftground.figures import save_figure
from onboard.flight.rotations import quat_to_euler
from onboard.log import read_log
from onboard.msgs import MotorThrusts

ROTOR_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]


class PlotError(ValueError):
    """The log lacks what the plot needs."""


@dataclass
class _Flight:
    fault_t_s: float | None = None
    fault_text: str = ""
    events: list[tuple[float, str, str]] = field(default_factory=list)
    fdi: list = field(default_factory=list)
    truth: list = field(default_factory=list)
    thrusts: list = field(default_factory=list)
    fc: list = field(default_factory=list)  # the flight computer's estimate: plotted where there is no truth
    commands: list = field(default_factory=list)

    def marks(self) -> list[tuple[float, str, str]]:
        """(t, label, colour) of the fault, the detection and the reconfiguration."""
        out = []
        if self.fault_t_s is not None:
            out.append((self.fault_t_s, "fault", "black"))
        for t, kind, text in self.events:
            if kind == "fdi" and text.startswith("failure detected"):
                out.append((t, "detected", "#d62728"))
            elif kind == "reconfigure":
                out.append((t, "reconfigured", "#2ca02c"))
        return out


def _read(path: Path, topics: set[str]) -> _Flight:
    f = _Flight()
    for topic, msg in read_log(path, topics=topics | {"faults", "events"}):
        if topic == "faults" and not msg.cleared and f.fault_t_s is None:
            f.fault_t_s = msg.t_s
            f.fault_text = f"rotor {msg.rotor} " + ("lost" if msg.kind.value == "loss" else f"at {msg.factor:.0%} thrust")
        elif topic == "events":
            f.events.append((msg.t_s, msg.kind, msg.text))
        elif topic == "fdi/status":
            f.fdi.append(msg)
        elif topic == "truth/vehicle_state":
            f.truth.append(msg)
        elif topic == "truth/motor_thrusts":
            f.thrusts.append(msg)
        elif topic == "fc/vehicle_state":
            f.fc.append(msg)
        elif topic == "fc/motor_commands":
            f.commands.append(msg)
    return f


def _axes_marks(ax, flight: _Flight, t0: float, scale: float = 1.0, label: bool = False) -> None:
    """Dashed lines at the fault, the detection and the reconfiguration (labelled with their delay)."""
    for t, name, colour in flight.marks():
        text = name if name == "fault" or flight.fault_t_s is None else f"{name} (+{(t - t0) * 1e3:.0f} ms)"
        ax.axvline((t - t0) * scale, color=colour, lw=1.0, ls="--", label=text if label else None)


def _window(t: np.ndarray, t0: float, before_s: float, after_s: float, has_fault: bool) -> np.ndarray:
    if not has_fault:
        return np.ones_like(t, dtype=bool)
    return (t >= t0 - before_s) & (t <= t0 + after_s)


def plot_residuals(log: Path, out: Path, before_s: float = 0.3, after_s: float = 1.0) -> dict:
    """Detection (nominal) and identification (rotor k failed) residuals around the fault."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    flight = _read(Path(log), {"fdi/status"})
    if not flight.fdi:
        raise PlotError(f"{log}: no 'fdi/status' messages (was the flight run with FDI, and logged?)")
    t = np.array([m.t_s for m in flight.fdi])
    r = np.array([m.residuals for m in flight.fdi])
    thr = np.array([m.thresholds[0] for m in flight.fdi])
    t0 = flight.fault_t_s if flight.fault_t_s is not None else 0.0
    sel = _window(t, t0, before_s, after_s, flight.fault_t_s is not None)
    if not sel.any():
        raise PlotError(f"{log}: no FDI messages within {before_s} s before to {after_s} s after the fault")
    x = (t[sel] - t0) * 1e3
    identified = next((m.detected_rotor for m in reversed(flight.fdi) if m.detected_rotor), None)

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
    ax0.plot(x, r[sel, 0], color="black", lw=1.5, label="nominal hypothesis")
    ax0.plot(x, thr[sel], color="#d62728", lw=1.0, ls=":", label="detection threshold (adaptive)")
    ax0.set_title("Detection: is the vehicle still the nominal one?")
    ax0.set_ylabel("residual (rad/s)")
    for k in range(1, 7):
        bold = k == identified
        ax1.plot(x, r[sel, k], color=ROTOR_COLOURS[k - 1], lw=2.2 if bold else 1.0,
                 label=f"rotor {k} failed" + (" (identified)" if bold else ""))
    ax1.set_title("Identification: which failed rotor explains it? (lowest wins)")
    for ax in (ax0, ax1):
        ax.set_xlabel("time from fault (ms)" if flight.fault_t_s is not None else "time (ms)")
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0.0)
        _axes_marks(ax, flight, t0, scale=1e3, label=ax is ax0)
        ax.legend(fontsize=8, loc="upper right")
    title = "FDI residuals"
    if flight.fault_t_s is not None:
        title += f": {flight.fault_text} at t = {flight.fault_t_s:.2f} s"
    title += f"; identified: rotor {identified}" if identified else "; nothing identified"
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    save_figure(fig, out, dpi=110)
    return {"out": str(out), "fault_t_s": flight.fault_t_s, "identified_rotor": identified,
            "samples": int(sel.sum())}


def plot_attitude(log: Path, out: Path, before_s: float = 2.0, after_s: float = 8.0) -> dict:
    """Roll, pitch, yaw, body rates and rotor thrusts/tilt through the failure and the recovery.

    From the truth (simulation); a log without it (a real flight, an imported PX4 log) is drawn from the
    flight computer's estimate (``fc/vehicle_state``) and its thrust commands (``fc/motor_commands``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    flight = _read(Path(log), {"truth/vehicle_state", "truth/motor_thrusts", "fc/vehicle_state", "fc/motor_commands"})
    estimate = not flight.truth
    if estimate:
        flight.truth = flight.fc
        flight.thrusts = [MotorThrusts(m.t_s, m.thrust_cmd_n, m.tilt_cmd_rad) for m in flight.commands]
    if not flight.truth:
        raise PlotError(f"{log}: no 'truth/vehicle_state' nor 'fc/vehicle_state' messages")
    t = np.array([m.t_s for m in flight.truth])
    eul = np.degrees(np.array([quat_to_euler(np.array(m.q_ned_frd)) for m in flight.truth]))
    eul[:, 2] = np.degrees(np.unwrap(np.radians(eul[:, 2])))
    rates = np.degrees(np.array([m.omega_frd_rad_s for m in flight.truth]))
    alt = -np.array([m.pos_ned_m[2] for m in flight.truth])
    t0 = flight.fault_t_s if flight.fault_t_s is not None else 0.0
    has_fault = flight.fault_t_s is not None
    sel = _window(t, t0, before_s, after_s, has_fault)
    x = t[sel] - t0

    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    for i, (name, colour) in enumerate((("roll", "#1f77b4"), ("pitch", "#ff7f0e"), ("yaw", "#2ca02c"))):
        axes[0].plot(x, eul[sel, i], color=colour, label=name)
        axes[1].plot(x, rates[sel, i], color=colour, label=f"{name} rate")
    axes[0].set_ylabel("attitude (deg)")
    axes[1].set_ylabel("body rate (deg/s)")
    axes[2].plot(x, alt[sel], color="black", label="height of the centre of mass")
    axes[2].set_ylabel("height (m)")
    if flight.thrusts:
        tt = np.array([m.t_s for m in flight.thrusts])
        th = np.array([m.thrust_n for m in flight.thrusts])
        tilt = np.degrees(np.array([m.tilt_rad for m in flight.thrusts]))
        st = _window(tt, t0, before_s, after_s, has_fault)
        for k in range(6):
            axes[3].plot(tt[st] - t0, th[st, k], color=ROTOR_COLOURS[k], label=f"rotor {k + 1}")
        tilted = np.flatnonzero(np.abs(tilt[st]).max(axis=0) > 0.1) if st.any() else []
        ax_tilt = axes[3].twinx()
        for k in tilted:
            ax_tilt.plot(tt[st] - t0, tilt[st, k], color=ROTOR_COLOURS[k], ls=":", lw=2,
                         label=f"rotor {k + 1} tilt")
        ax_tilt.set_ylabel("servo tilt (deg), dotted")
        if len(tilted):
            ax_tilt.legend(fontsize=8, loc="lower right")
    axes[3].set_ylabel("rotor thrust command (N)" if estimate else "rotor thrust (N)")
    axes[3].set_xlabel("time from fault (s)" if has_fault else "time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        _axes_marks(ax, flight, t0, label=ax is axes[0])
        ax.legend(fontsize=8, loc="upper right", ncol=3)
    title = "Attitude through failure and recovery" if has_fault else "Attitude"
    if has_fault:
        title += f": {flight.fault_text} at t = {flight.fault_t_s:.2f} s"
    if estimate:
        title += " (the flight computer's estimate)"
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    save_figure(fig, out, dpi=110)
    after = sel & (t >= t0) if has_fault else sel
    return {"out": str(out), "fault_t_s": flight.fault_t_s,
            "max_abs_roll_pitch_deg": float(np.abs(eul[after, :2]).max()) if after.any() else math.nan}


def plot_landing(log: Path, out: Path) -> dict:
    """A precision landing: top view with the pad, height against time with the phases, estimate against truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    truth, status, pad = [], [], None
    for topic, msg in read_log(Path(log), topics={"truth/vehicle_state", "landing/status", "truth/pad"}):
        if topic == "truth/vehicle_state":
            truth.append(msg)
        elif topic == "landing/status":
            status.append(msg)
        elif pad is None:
            pad = msg
    if not status or pad is None:
        raise PlotError(f"{log}: no precision landing in this log (no 'landing/status' or 'truth/pad' messages)")
    t0 = status[0].t_s
    tt = np.array([m.t_s for m in truth])
    keep = tt >= t0 - 2.0
    pos = np.array([m.pos_ned_m for m in truth])[keep]
    tt = tt[keep]
    pn, pe = pad.pos_ned_m[0], pad.pos_ned_m[1]
    ts = np.array([m.t_s for m in status])
    # the estimate: vehicle minus pad from vision; the truth at the same times
    est = np.array([[np.nan] * 3 if m.pad_pos_ned_m is None else [-v for v in m.pad_pos_ned_m] for m in status])
    true_rel = np.column_stack([np.interp(ts, tt, pos[:, i]) for i in range(3)]) - np.array([pn, pe, 0.0])
    fig = plt.figure(figsize=(13, 8))
    ax_top = fig.add_subplot(1, 2, 1)
    half = pad.size_m / 2
    ax_top.add_patch(Rectangle((pe - half, pn - half), 2 * half, 2 * half, fill=False, lw=2, color="black",
                               label=f"pad ({pad.size_m:.2f} m)"))
    ax_top.plot(pos[:, 1], pos[:, 0], color="#1f77b4", lw=1, label="vehicle (truth)")
    ax_top.plot(est[:, 1] + pe, est[:, 0] + pn, ".", ms=2, color="#ff7f0e", label="vision estimate")
    ax_top.plot(pos[-1, 1], pos[-1, 0], "x", ms=12, mew=3, color="#d62728",
                label=f"last position, {100 * math.hypot(pos[-1, 0] - pn, pos[-1, 1] - pe):.1f} cm off")
    ax_top.set_xlabel("east (m)")
    ax_top.set_ylabel("north (m)")
    ax_top.set_aspect("equal")
    span = max(1.0, float(np.nanmax(np.abs(np.column_stack([pos[:, 0] - pn, pos[:, 1] - pe])))) * 1.1)
    ax_top.set_xlim(pe - span, pe + span)
    ax_top.set_ylim(pn - span, pn + span)
    ax_top.grid(alpha=0.3)
    ax_top.legend(fontsize=8, loc="upper left")
    ax_top.set_title("Top view")
    ax_h = fig.add_subplot(2, 2, 2)
    ax_h.plot(tt - t0, -pos[:, 2], color="black", label="height (truth)")
    ax_h.plot(ts - t0, -est[:, 2], ".", ms=2, color="#ff7f0e", label="height (vision)")
    phases = [(m.t_s, m.phase.value) for k, m in enumerate(status) if k == 0 or m.phase != status[k - 1].phase]
    colours = {"align": "#c6dbef", "descend": "#c7e9c0", "handover": "#fdd0a2", "final": "#dadaeb",
               "hold": "#fcbba1", "reacquire": "#fc9272", "abort": "#fb6a4a", "touchdown": "#d9d9d9",
               "disarm": "#d9d9d9"}
    for k, (tp, name) in enumerate(phases):
        end = phases[k + 1][0] if k + 1 < len(phases) else ts[-1]
        ax_h.axvspan(tp - t0, end - t0, color=colours.get(name, "#eeeeee"), alpha=0.6)
        ax_h.text(tp - t0, 1.0, f" {name}", rotation=90, va="top", fontsize=7, transform=ax_h.get_xaxis_transform())
    ax_h.set_ylabel("height above the pad (m)")
    ax_h.grid(alpha=0.3)
    ax_h.legend(fontsize=8, loc="upper right")
    ax_h.set_title("Descent and phases")
    ax_e = fig.add_subplot(2, 2, 4, sharex=ax_h)
    err = est - true_rel
    ax_e.plot(ts - t0, 100 * np.hypot(err[:, 0], err[:, 1]), color="#9467bd", label="estimate error, horizontal")
    ax_e.plot(ts - t0, 100 * np.abs(err[:, 2]), color="#8c564b", label="estimate error, vertical")
    ax_e.plot(ts - t0, 100 * np.hypot(true_rel[:, 0], true_rel[:, 1]), color="#1f77b4", lw=1,
              label="vehicle off the pad centre (truth)")
    ax_e.set_ylabel("cm")
    ax_e.set_xlabel("time since the landing started (s)")
    ax_e.set_yscale("symlog", linthresh=1.0)
    ax_e.grid(alpha=0.3)
    ax_e.legend(fontsize=8, loc="upper right")
    fig.suptitle("Precision landing")
    fig.tight_layout()
    save_figure(fig, out, dpi=110)
    return {"out": str(out), "touchdown_error_m": float(math.hypot(pos[-1, 0] - pn, pos[-1, 1] - pe))}
