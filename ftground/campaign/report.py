"""`ftground campaign report`: a Markdown summary and PNG plots of a campaign folder's rows.

A flight is **safe** when it landed (no crash, no timeout) with the touchdown within
``flight.PAD_TOLERANCE_M`` of the pad's centre; **unsafe** otherwise (crashed, off the pad, timed out,
error). Probabilities are given with Wilson intervals at the campaign's confidence; the lowest safe
failure height uses the one-sided exact bound (:func:`ftground.campaign.stats.lowest_safe_height`).
"""

from __future__ import annotations

import io
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from ftground.campaign import stats
from ftground.campaign.flight import PAD_TOLERANCE_M
from ftground.campaign.store import Store, StoreError
from onboard.files import write_atomic

_RENDERED = ("rendered (every camera frame rendered from the true pose and run through the pad detector: the "
             "fidelity reference)")
CAMERA_MODE_TEXT = {"rendered": _RENDERED, "render": _RENDERED,
                    "model": ("model (the measured camera model: the pad's corners projected from the true pose "
                              "with the detector's measured corner noise and dropout, onboard/params/"
                              "camera_noise.yaml; the same pose step and flight core)")}


def _fmt(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}g}" if isinstance(x, float) else str(x)


def _save(fig, path: Path) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    write_atomic(path, buf.getvalue())
    return path.name


def _figure(ncols: int = 1, nrows: int = 1, w: float = 5.0, h: float = 3.6):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * ncols, h * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _height(r: dict) -> float | None:
    return r.get("fault_below_m")


def _severity(r: dict) -> tuple:
    """Worst first: errors, crashes, timeouts, then off the pad by the landing error."""
    rank = {"error": 0, "crashed": 1, "timeout": 2, "aborted": 3}.get(r["outcome"], 4)
    return (rank, -(r.get("landing_error_m") or 0.0), -(r.get("touchdown_speed_m_s") or 0.0))


def write_report(store: Store, to: Path, worst: int = 10) -> dict[str, Any]:
    """Write ``to``/report.md and its plots; returns the summary (also the --json line)."""
    meta = store.meta()
    rows = store.rows()
    if not rows:
        raise StoreError(f"{store.root}: no flights written yet; nothing to report")
    conf, risk = float(meta.get("confidence", 0.95)), float(meta.get("risk", 0.1))
    to = Path(to)
    to.mkdir(parents=True, exist_ok=True)
    n = len(rows)
    outcomes: dict[str, int] = defaultdict(int)
    for r in rows:
        outcomes[r["outcome"]] += 1
    winds = sorted({r["wind_m_s"] for r in rows if r["wind_m_s"] is not None}) or [None]
    rotors = sorted({r["fault_rotor"] for r in rows if r["fault_rotor"] is not None})
    heights = sorted({_height(r) for r in rows if _height(r) is not None})
    md: list[str] = [f"# Campaign report: {meta['name']}", ""]
    md += [f"- flights: {n} of {meta['flights']} written ({'complete' if n >= meta['flights'] else 'not complete'})",
           f"- camera mode: {CAMERA_MODE_TEXT.get(meta.get('camera_mode'), meta.get('camera_mode'))}",
           f"- outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())),
           f"- safe: landed within {PAD_TOLERANCE_M} m of the pad centre; intervals: Wilson, {conf:.0%}",
           f"- software: {', '.join(sorted({str(r['version']) + ' ' + str(r['git'] or '') for r in rows}))}", ""]
    summary: dict[str, Any] = {"name": meta["name"], "flights": n, "outcomes": dict(outcomes),
                               "confidence": conf, "risk": risk, "camera_mode": meta.get("camera_mode")}
    plots: list[str] = []

    # ---- probability of a crash and of missing the pad against the failure height, per rotor and wind
    if heights:
        cells: dict[tuple, list[dict]] = defaultdict(list)
        for r in rows:
            if _height(r) is not None:
                cells[(r["wind_m_s"], r["fault_rotor"], _height(r))].append(r)
        for what, key, title in (("crash", lambda r: bool(r["crashed"]), "P(crash)"),
                                 ("unsafe", lambda r: not r["safe"], "P(not landed on the pad)")):
            fig, axes = _figure(len(winds))
            for ax, w in zip(axes[0], winds):
                for rotor in rotors:
                    xs, ps, lo, hi = [], [], [], []
                    for h in heights:
                        c = cells.get((w, rotor, h), [])
                        if not c:
                            continue
                        p, a, b = stats.wilson(sum(key(r) for r in c), len(c), conf)
                        xs.append(h)
                        ps.append(p)
                        lo.append(p - a)
                        hi.append(b - p)
                    if xs:
                        ax.errorbar(xs, ps, yerr=[lo, hi], marker="o", capsize=3, label=f"rotor {rotor}")
                ax.set_title(f"wind {_fmt(w)} m/s")
                ax.set_xlabel("failure height (m)")
                ax.set_ylabel(f"{title}, {conf:.0%} Wilson")
                ax.set_ylim(-0.02, 1.02)
                ax.grid(alpha=0.3)
                ax.legend(fontsize=7)
            plots.append(_save(fig, to / f"p_{what}_vs_height.png"))
        # the lowest safe failure height per rotor and wind
        k_need = stats.flights_needed(risk, conf)
        md += ["## Lowest safe failure height", "",
               f"The lowest tested failure height from which, at that height and every tested height above it, "
               f"the one-sided {conf:.0%} upper bound (exact, Clopper-Pearson) of P(not landed on the pad) is at "
               f"most {risk:.0%}. Showing this takes at least {k_need} flights per cell without an unsafe one. "
               f"Columns: wind (m/s). Each cell: that height, then in brackets the unsafe flights of the flights "
               f"flown at it and above, and the largest of those heights' upper bounds (the interval that decides); "
               f"'-': not shown safe at any tested height, with the same figures for the lowest height from which "
               f"no flight was unsafe, if any.", ""]
        md.append("| rotor | " + " | ".join(f"{_fmt(w)} m/s" for w in winds) + " |")
        md.append("|---|" + "---|" * len(winds))
        lowest: dict[str, dict[str, float | None]] = {}
        detail: dict[str, dict[str, dict]] = {}
        for rotor in rotors + ["all"]:
            cols = []
            for w in winds:
                by_h = {}
                for h in heights:
                    c = [r for rr, cl in cells.items() if rr[0] == w and rr[2] == h and (rotor == "all" or rr[1] == rotor)
                         for r in cl]
                    if c:
                        by_h[h] = (sum(not r["safe"] for r in c), len(c))
                low = stats.lowest_safe_height(by_h, risk, conf) if by_h else None
                lowest.setdefault(str(rotor), {})[_fmt(w)] = low
                d = _from_height(by_h, low, conf)
                detail.setdefault(str(rotor), {})[_fmt(w)] = d
                cols.append(_lowest_cell(low, d))
            md.append(f"| {rotor} | " + " | ".join(cols) + " |")
        summary["lowest_safe_height_m"] = lowest
        summary["lowest_safe_height_detail"] = detail
        md += ["", "### P(not landed on the pad) by failure height (all rotors)", "",
               "| wind (m/s) | " + " | ".join(f"{_fmt(h)} m" for h in heights) + " |",
               "|---|" + "---|" * len(heights)]
        for w in winds:
            cols = []
            for h in heights:
                c = [r for rr, cl in cells.items() if rr[0] == w and rr[2] == h for r in cl]
                if c:
                    k = sum(not r["safe"] for r in c)
                    p, a, b = stats.wilson(k, len(c), conf)
                    cols.append(f"{k}/{len(c)} [{a:.2f}, {b:.2f}]")
                else:
                    cols.append("-")
            md.append(f"| {_fmt(w)} | " + " | ".join(cols) + " |")
        md += ["", "![P(crash)](p_crash_vs_height.png)", "", "![P(not on the pad)](p_unsafe_vs_height.png)", ""]

    # ---- landing error CDF per wind
    landed = [r for r in rows if r["outcome"] == "landed" and r["landing_error_m"] is not None]
    md += ["## Landing error", "", "| wind (m/s) | landed | median (m) | p95 (m) | max (m) |", "|---|---|---|---|---|"]
    fig, axes = _figure()
    ax = axes[0][0]
    summary["landing_error_m"] = {}
    for w in winds:
        errs = [r["landing_error_m"] for r in landed if r["wind_m_s"] == w]
        s = stats.summary(errs)
        summary["landing_error_m"][_fmt(w)] = s
        md.append(f"| {_fmt(w)} | {s['n']} | {_fmt(s['median'])} | {_fmt(s['p95'])} | {_fmt(s['max'])} |")
        x, y = stats.ecdf(errs)
        if x.size:
            ax.step(x, y, where="post", label=f"wind {_fmt(w)} m/s (n={x.size})")
    ax.axvline(PAD_TOLERANCE_M, color="k", ls=":", lw=1, label="pad tolerance")
    ax.set_xlabel("landing error (m)")
    ax.set_ylabel("fraction of landed flights")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    plots.append(_save(fig, to / "landing_error_cdf.png"))
    md += ["", "![landing error CDF](landing_error_cdf.png)", ""]

    # ---- FDI latency and time to land
    det = [r["detection_latency_s"] for r in rows]
    ident = [r["identification_latency_s"] for r in rows]
    faulted = [r for r in rows if r["fault_rotor"] is not None and r["fault_t_s"] is not None]
    correct = sum(bool(r["identified_correct"]) for r in faulted)
    md += ["## Fault detection and identification", "",
           f"- identification latency (s): {_fmt_summary(stats.summary(ident))}",
           f"- detection latency (s): {_fmt_summary(stats.summary(det))}",
           f"- rotor identified correctly: {correct} of {len(faulted)} flights with a fault injected"
           + (f" ({_interval(correct, len(faulted), conf)})" if faulted else ""),
           f"- false alarms: {sum(r['false_alarms'] or 0 for r in rows)}", ""]
    summary["identification_latency_s"] = stats.summary(ident)
    fig, axes = _figure(2)
    for ax, vals, title in ((axes[0][0], ident, "identification latency (s)"), (axes[0][1], [r["time_to_land_s"] for r in rows],
                                                                               "time to land (s)")):
        a = stats.clean(vals)
        if a.size:
            ax.hist(a, bins=min(40, max(5, a.size // 5)))
        ax.set_xlabel(title)
        ax.set_ylabel("flights")
        ax.grid(alpha=0.3)
    plots.append(_save(fig, to / "fdi_latency_time_to_land.png"))
    md += [f"- time to land (s), from the start of the landing: {_fmt_summary(stats.summary([r['time_to_land_s'] for r in rows]))}",
           "", "![FDI latency and time to land](fdi_latency_time_to_land.png)", ""]

    # ---- the worst flights, with the commands that fly each again
    bad = sorted((r for r in rows if not r["safe"]), key=_severity)[:worst]
    if not bad:
        bad = sorted(landed, key=lambda r: -(r["landing_error_m"] or 0.0))[:worst]
    md += ["## Worst flights", "", "Each replays alone with its command (it writes the flight's MCAP log).", ""]
    for r in bad:
        why = r["crash_reason"] or (r["error"].strip().splitlines()[-1] if r["error"] else None) or (
            f"landing error {_fmt(r['landing_error_m'])} m" if r["landing_error_m"] is not None else r["outcome"])
        md += [f"- flight {r['flight_id']} (seed {r['seed']}): **{r['outcome']}**, {why}; rotor "
               f"{_fmt(r['fault_rotor'])} at {_fmt(_height(r))} m, wind {_fmt(r['wind_m_s'])} m/s",
               f"  `{r['replay']}`"]
    summary["worst"] = [r["flight_id"] for r in bad]
    path = write_atomic(to / "report.md", "\n".join(md) + "\n")
    summary.update(report=str(path), plots=[str(to / p) for p in plots])
    return summary


def _from_height(by_h: dict[float, tuple[int, int]], low: float | None, conf: float) -> dict:
    """For a lowest safe height ``low`` (or, when None, the lowest height from which no tested flight was unsafe):
    that height, the unsafe flights and flights at it and above, and the largest one-sided upper bound of
    P(unsafe) among those heights (the one that decides whether the height is shown safe)."""
    heights = sorted(by_h)
    h0 = low
    if h0 is None:
        for h in reversed(heights):
            if by_h[h][0]:
                break
            h0 = h
    if h0 is None:
        return {"height_m": None, "unsafe": None, "flights": None, "upper_bound": None}
    above = [by_h[h] for h in heights if h >= h0]
    return {"height_m": h0, "unsafe": sum(k for k, _ in above), "flights": sum(n for _, n in above),
            "upper_bound": round(max(stats.upper_bound(k, n, conf) for k, n in above), 4)}


def _lowest_cell(low: float | None, d: dict) -> str:
    if d["height_m"] is None:
        return "-"
    figures = f"{d['unsafe']}/{d['flights']} unsafe, P <= {d['upper_bound']:.1%}"
    return f"{_fmt(low)} m ({figures})" if low is not None else f"- (none unsafe from {_fmt(d['height_m'])} m: {figures})"


def _interval(k: int, n: int, conf: float) -> str:
    p, a, b = stats.wilson(k, n, conf)
    return f"{p:.1%}, {conf:.0%} interval [{a:.1%}, {b:.1%}]"


def _fmt_summary(s: dict) -> str:
    if not s["n"]:
        return "none"
    return f"median {_fmt(s['median'])}, p95 {_fmt(s['p95'])}, max {_fmt(s['max'])} (n={s['n']})"
