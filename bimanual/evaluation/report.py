"""The comparison's report: a text table for the terminal and report.html with figures and replays.

Both read the dict that ``bimanual.evaluation.compare.run_comparison`` writes to results.json. The figures
are matplotlib ``Figure`` objects (no pyplot, so no backend is chosen; notebooks can show them),
embedded as PNGs in the HTML as base64 ``data:`` URIs, so report.html is one file;
each attempted cell links its Meshcat replay (``replays/<design>__<task>.html`` beside it).
"""

from __future__ import annotations

import base64
import html
import io
import statistics
from pathlib import Path

from matplotlib.figure import Figure

from bimanual.evaluation.results import error_bar

COLUMNS = ("design", "task", "success (95% CI)", "delivered", "makespan", "idle L / R", "min arm dist",
           "contacts", "grasp compute", "plan compute", "failures")


def _fmt(value: float | None, scale: float = 1.0, unit: str = "", digits: int = 3) -> str:
    """Formats a number (``-`` for None) with ``digits`` significant digits."""
    return "-" if value is None else f"{value * scale + 0.0:.{digits}g}{unit}"  # + 0.0: no "-0"


def cell_row(cell: dict) -> list[str]:
    """Returns one cell's table row (the COLUMNS), or its design, task and reason when not attempted.

    Args:
        cell: An entry of results.json's "cells".

    Returns:
        The row's strings: len(COLUMNS) of them for an attempted cell, else 3.
    """
    if not cell["attempted"]:
        return [cell["design"], cell["task"], f"not attempted: {cell['reason']}"]
    s = cell["summary"]
    low, high = s["success_ci95"]
    successes = s.get("successes", round(s["success_rate"] * s["trials"]))
    idle = s["median_idle_time_s"]
    failures = ", ".join(f"{reason} x{count}" for reason, count in s["failures"].items()) or "none"
    if s.get("errors"):
        failures += f"; errors (trials that raised) x{s['errors']}"
    return [
        cell["design"], cell["task"],
        f"{successes}/{s['trials']} {s['success_rate']:.0%} ({low:.0%}-{high:.0%})",
        f"{s['objects_delivered']}/{s['objects_total']}",
        _fmt(s["median_makespan_s"], unit=" s"),
        f"{idle['left']:.1f} / {idle['right']:.1f} s",
        _fmt(s["min_arm_distance_m"], unit=" m"),
        str(s["arm_contacts"]),
        _fmt(s["median_grasp_compute_s"], 1e3, " ms"),
        _fmt(s["median_plan_compute_s"], 1e3, " ms"),
        failures,
    ]


def format_table(results: dict) -> str:
    """Returns the comparison as a text table (medians over trials; not attempted cells with the reason).

    Args:
        results: The content of results.json.

    Returns:
        The table, one line per cell, then the trials' seeds and time limit.
    """
    rows = [cell_row(cell) for cell in results["cells"]]
    full = [row for row in rows if len(row) == len(COLUMNS)]
    widths = [max(len(r[i]) for r in [list(COLUMNS)] + full) for i in range(len(COLUMNS) - 1)]

    def line(row: list[str]) -> str:
        if len(row) < len(COLUMNS):  # not attempted: the reason spans the measured columns
            return "  ".join([row[0].ljust(widths[0]), row[1].ljust(widths[1]), row[2]])
        return "  ".join([c.ljust(w) for c, w in zip(row, widths)] + [row[-1]])

    meta = results["metadata"]
    limit = "each task's own" if meta["time_limit_s"] is None else f"{meta['time_limit_s']:g} s"
    footer = (f"seeds {meta['seeds'][0]}..{meta['seeds'][-1]} per cell; time limit {limit}; "
              "makespan, idle and compute times are medians, min arm distance the minimum, contacts the sum")
    return "\n".join([line(list(COLUMNS)), line(["-" * w for w in widths] + ["-" * 8])]
                     + [line(row) for row in rows] + [footer])


def _attempted(results: dict) -> list[dict]:
    """Returns the attempted cells."""
    return [cell for cell in results["cells"] if cell["attempted"]]


def _cell_trials(results: dict, cell: dict) -> list[dict]:
    """Returns the trial records of one cell, in seed order."""
    return sorted((t for t in results["trials"] if t["design"] == cell["design"] and t["task"] == cell["task"]),
                  key=lambda t: t["seed"])


def _label(cell: dict) -> str:
    """Returns a cell's axis label: design over task."""
    return f"{cell['design']}\n{cell['task']}"


def outcome_figure(results: dict) -> Figure:
    """Returns success rates with their Wilson 95% intervals and the share of objects delivered."""
    cells = _attempted(results)
    x = range(len(cells))
    fig = Figure(figsize=(11, 3.8))
    axes = fig.subplots(1, 2)
    rates = [c["summary"]["success_rate"] for c in cells]
    bars = [error_bar(r, c["summary"]["success_ci95"]) for r, c in zip(rates, cells)]
    errors = [[below for below, _ in bars], [above for _, above in bars]]
    axes[0].bar(x, rates, yerr=errors, capsize=6, color="tab:green")
    axes[0].set_title("success rate (Wilson 95% interval)")
    delivered = [c["summary"]["objects_delivered"] / c["summary"]["objects_total"] if c["summary"]["objects_total"]
                 else 0.0 for c in cells]
    axes[1].bar(x, delivered, color="tab:blue")
    axes[1].set_title("objects delivered")
    for ax in axes:
        ax.set_xticks(list(x), [_label(c) for c in cells], fontsize=8)
        ax.set_ylim(0, 1.05)
    fig.tight_layout()
    return fig


def _per_trial_plot(ax, results: dict, values, title: str, ylabel: str) -> None:
    """Plots one value per trial (dots) and its median (a bar) for every attempted cell."""
    cells = _attempted(results)
    for i, cell in enumerate(cells):
        ys = [y for y in (values(t) for t in _cell_trials(results, cell)) if y is not None]
        if ys:
            ax.bar(i, statistics.median(ys), color="lightgray", edgecolor="k")
            ax.plot([i] * len(ys), ys, "o", color="k", markersize=4)
    ax.set_xticks(range(len(cells)), [_label(c) for c in cells], fontsize=8)
    ax.set_title(title)
    ax.set_ylabel(ylabel)


def time_figure(results: dict) -> Figure:
    """Returns the makespan and the idle time of each arm per trial (bars: medians)."""
    fig = Figure(figsize=(14, 3.8))
    axes = fig.subplots(1, 3)
    _per_trial_plot(axes[0], results, lambda t: t["makespan_s"], "makespan (all delivered)", "s")
    _per_trial_plot(axes[1], results, lambda t: t["idle_time_s"].get("left"), "idle time, left arm", "s")
    _per_trial_plot(axes[2], results, lambda t: t["idle_time_s"].get("right"), "idle time, right arm", "s")
    fig.tight_layout()
    return fig


def safety_figure(results: dict) -> Figure:
    """Returns the minimum arm-arm distance and the arm contacts per trial."""
    fig = Figure(figsize=(11, 3.8))
    axes = fig.subplots(1, 2)
    _per_trial_plot(axes[0], results, lambda t: t["min_arm_distance_m"], "minimum distance between the arms", "m")
    _per_trial_plot(axes[1], results, lambda t: t["arm_contacts"], "arm-arm contacts", "count")
    fig.tight_layout()
    return fig


def compute_figure(results: dict) -> Figure:
    """Returns the grasp and planning compute time per call (log scale, every call of every trial)."""
    cells = _attempted(results)
    fig = Figure(figsize=(11, 3.8))
    axes = fig.subplots(1, 2)
    for ax, field, title in ((axes[0], "grasp_compute_s", "grasp selection per call"),
                             (axes[1], "plan_compute_s", "path planning per call")):
        for i, cell in enumerate(cells):
            ms = [1e3 * v for t in _cell_trials(results, cell) for v in t[field]]
            if ms:
                ax.plot([i] * len(ms), ms, "o", alpha=0.5, markersize=4)
                ax.hlines(statistics.median(ms), i - 0.3, i + 0.3, color="k")
            else:
                ax.text(i, 0.5, "none", ha="center", transform=ax.get_xaxis_transform())
        ax.set_yscale("log")
        ax.set_xticks(range(len(cells)), [_label(c) for c in cells], fontsize=8)
        ax.set_xlim(-0.5, len(cells) - 0.5)
        ax.set_title(title)
        ax.set_ylabel("ms (line: median)")
    fig.tight_layout()
    return fig


FIGURES = {
    "Outcomes": outcome_figure,
    "Time: makespan and idle arms": time_figure,
    "Safety: arm distance and contacts": safety_figure,
    "Compute: grasps and plans": compute_figure,
}


def png_data_uri(fig: Figure) -> str:
    """Returns a figure as a base64 PNG ``data:`` URI."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def render_html(results: dict) -> str:
    """Returns report.html: metadata, the table with one replay link per attempted cell, the figures.

    Args:
        results: The content of results.json (at least one attempted cell for the figures).

    Returns:
        The HTML text.
    """
    meta = results["metadata"]
    esc = html.escape
    header = "".join(f"<th>{esc(c)}</th>" for c in COLUMNS + ("replay",))
    body = []
    for cell in results["cells"]:
        row = cell_row(cell)
        if cell["attempted"]:
            cells = "".join(f"<td>{esc(v)}</td>" for v in row)
            link = f'<td><a class="replay" href="{esc(cell["replay"])}">replay (seed {cell["seeds"][0]})</a></td>'
            body.append(f"<tr>{cells}{link}</tr>")
        else:
            body.append(f'<tr class="not-attempted"><td>{esc(row[0])}</td><td>{esc(row[1])}</td>'
                        f'<td colspan="{len(COLUMNS) - 1}">{esc(row[2])}</td></tr>')
    figures = "".join(f'<h2>{esc(title)}</h2>\n<img alt="{esc(title)}" src="{png_data_uri(make(results))}">\n'
                      for title, make in FIGURES.items() if _attempted(results))
    measured = meta["measured"]
    commits = ", ".join(f"<code>{esc(c)}</code>" for c in measured["git_commits"]) or "none"
    dirty = " (with uncommitted changes)" if measured["git_dirty"] else ""
    limit = "each task's own" if meta["time_limit_s"] is None else f"{meta['time_limit_s']:g} s"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>bimanual: comparing the designs</title>
<style>body{{font-family:sans-serif;margin:2em}} table{{border-collapse:collapse;font-size:90%}}
td,th{{border:1px solid #bbb;padding:3px 6px}} tr.not-attempted{{color:#777}} img{{max-width:100%}}</style>
</head><body>
<h1>Comparing the designs</h1>
<p>{meta['trials']} trials per attempted cell, seeds {meta['seeds'][0]}..{meta['seeds'][-1]}, time limit {esc(limit)}.
Trials measured {esc(str(measured['first']))} to {esc(str(measured['last']))} at commit {commits}{dirty};
report written {esc(meta['measured_at'])} with bimanual {esc(meta['bimanual_version'])},
Drake {esc(meta['drake_version'])}, Python {esc(meta['python_version'])}.
Makespan, idle and compute times are medians; the minimum arm distance is the minimum over trials; contacts are summed.
Each replay is a self-contained Meshcat recording of the cell's first trial.</p>
<table><thead><tr>{header}</tr></thead><tbody>
{chr(10).join(body)}
</tbody></table>
{figures}</body></html>
"""


def write_report(results: dict, path: str | Path) -> Path:
    """Writes report.html; returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_html(results))
    return path
