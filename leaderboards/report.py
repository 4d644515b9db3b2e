"""Leaderboard rendering: Markdown (also what the terminal shows) and a self-contained HTML report.

Measured rows and the paper's reported rows live in separate tables, always. The HTML report
embeds its charts as base64 PNG and has no external resource at all, so it opens offline, from a
CI artefact or an e-mail attachment.
"""

from __future__ import annotations

import html as _html
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from leaderboards.aggregate import HEADLINE_METRICS, Cell, Leaderboard
from leaderboards.reported import REPORTED_HIGHER_IS_BETTER, REPORTED_METRICS, REPORTED_ROWS, SOURCE
from zerohoi_env.io import atomic_write_text

#: Metrics drawn as charts in the HTML report (the tables hold every metric).
CHART_METRICS = HEADLINE_METRICS + ("success",)


def fmt_value(v: float | None) -> str:
    """1 decimal from 10 up, 2 decimals down to 0.1, 3 significant digits below (like the paper)."""
    if v is None:
        return "n/a"
    if abs(v) >= 10:
        return f"{v:.1f}"
    if v != 0 and abs(v) < 0.1:
        return f"{v:.3g}"
    return f"{v:.2f}"


def fmt_cell(cell: Cell | None) -> str:
    """``mean ± std`` over seeds, the mean alone for one seed, ``n/a`` when not available."""
    if cell is None or cell.mean is None:
        return "n/a"
    if cell.n > 1:
        return f"{fmt_value(cell.mean)} ± {fmt_value(cell.std)}"
    return fmt_value(cell.mean)


def _header(board: Leaderboard, metrics: Sequence[str]) -> list[str]:
    out = []
    for name in metrics:
        meta = board.meta(name)
        out.append(f"{name} {meta.arrow} ({meta.unit})" if meta.unit else f"{name} {meta.arrow}")
    return out


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _seed_note(board: Leaderboard) -> str:
    counts = sorted({len(s) for s in board.seeds.values()})
    if counts == [1]:
        return "one seed each"
    return f"mean ± std over {'/'.join(map(str, counts))} seeds"


def markdown(board: Leaderboard, metrics: Sequence[str] | None = None, failed_jobs: Sequence[Mapping] = (), per_task: bool = True) -> str:
    """The leaderboard as Markdown: measured overall table, reported block, per-task tables."""
    metrics = [m for m in (metrics or board.metric_names) if m in board.metric_names]
    lines = ["## Leaderboard (measured)", ""]
    if not board.methods:
        lines += ["No results stored yet.", ""]
    else:
        common = board.common_tasks
        lines.append(
            f"Mean over the {len(common)} task(s) that every listed method has results for"
            f"{': ' + ', '.join(common) if common else ''} ({_seed_note(board)})."
        )
        left_out = [t for t in board.tasks if t not in common]
        if left_out:
            lines.append(f"Left out of the mean (not every method has them): {', '.join(left_out)}.")
        lines.append("")
        rows = []
        for method in board.methods:
            cells = []
            for name in metrics:
                text = fmt_cell(board.overall.get((method, name)))
                cells.append(f"**{text}**" if method in board.best(name) else text)
            rows.append([method] + cells)
        lines += _md_table(["Method"] + _header(board, metrics), rows) + [""]
    for w in board.warnings():
        lines.append(f"> warning: {w}")
    if board.warnings():
        lines.append("")

    lines += [f"## {SOURCE}", ""]
    lines += _md_table(
        ["Method"] + [f"{m} {'↑' if REPORTED_HIGHER_IS_BETTER[m] else '↓'}" for m in REPORTED_METRICS],
        [[r.method] + [fmt_value(r.values[m]) for m in REPORTED_METRICS] for r in REPORTED_ROWS],
    )
    lines.append("")

    if per_task and board.methods:
        lines += ["## Per task", ""]
        for task in board.tasks:
            hashes = ", ".join(sorted(h[:12] for h in board.bundle_hashes.get(task, ())))
            lines += [f"### {task} (bundle {hashes})", ""]
            rows = []
            for method in board.methods:
                if (method, task) not in board.seeds:
                    continue
                cells = []
                for name in metrics:
                    text = fmt_cell(board.per_task.get((method, task, name)))
                    cells.append(f"**{text}**" if method in board.best(name, task) else text)
                rows.append([method] + cells)
            lines += _md_table(["Method"] + _header(board, metrics), rows) + [""]

    if failed_jobs:
        lines += [f"## Failed jobs ({len(failed_jobs)})", ""]
        for j in failed_jobs:
            error_lines = (j.get("error") or "").strip().splitlines() or [""]
            # A traceback ends with the exception's own line, the one that says what went wrong.
            lines.append(f"- {j['method']} / {j['task']} / seed {j['seed']}: {error_lines[-1]}")
        lines.append("")
    return "\n".join(lines)


# -- HTML ------------------------------------------------------------------------------------

_CSS = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px;color:#222;padding:0 1em}
table{border-collapse:collapse;margin:.5em 0 1.5em}
th,td{border:1px solid #ccc;padding:.3em .6em;text-align:right}
th:first-child,td:first-child{text-align:left}
thead th{background:#f0f0f0}
td.best{font-weight:bold;background:#e8f5e9}
.reported{background:#fff8e1}
.warn{color:#a15c00}
code,pre{background:#f6f6f6;padding:.1em .3em}
pre{white-space:pre-wrap;padding:.5em}
img{max-width:100%}
.charts{display:flex;flex-wrap:wrap;gap:1em}
"""


def _e(text) -> str:
    return _html.escape(str(text), quote=True)


def _html_table(table_id: str, header: Sequence[str], rows: Sequence[tuple[str, Sequence[tuple[str, bool]]]], css_class: str = "") -> str:
    """``rows``: (label HTML, [(cell HTML, is_best), ...]); callers escape their text."""
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = []
    for label_html, cells in rows:
        tds = "".join(f'<td class="best">{t}</td>' if best else f"<td>{t}</td>" for t, best in cells)
        body.append(f"<tr><td>{label_html}</td>{tds}</tr>")
    cls = f' class="{css_class}"' if css_class else ""
    return f'<table id="{_e(table_id)}"{cls}><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def _run_links(board: Leaderboard, method: str) -> str:
    ids = sorted(board.run_ids.get(method, ()))
    return " ".join(f'<a href="#run-{i}">run {i}</a>' for i in ids)


def html_report(
    board: Leaderboard,
    runs: Sequence[Mapping] = (),
    artefacts: Sequence[Mapping] = (),
    failed_jobs: Sequence[Mapping] = (),
    base_dir: str | os.PathLike = ".",
    title: str = "zerohoi leaderboard",
) -> str:
    """A self-contained HTML page; artefact links are made relative to ``base_dir``."""
    from leaderboards import charts as charts_mod

    metrics = board.metric_names
    header = ["Method"] + _header(board, metrics) + ["Runs"]
    parts = [
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f'<link rel="icon" href="data:,"><title>{_e(title)}</title><style>{_CSS}</style></head><body>',
        f"<h1>{_e(title)}</h1>",
    ]

    parts.append("<h2>Measured</h2>")
    if board.methods:
        common = board.common_tasks
        parts.append(
            f"<p>Mean over the {len(common)} task(s) that every listed method has results for: "
            f"{_e(', '.join(common) or 'none')} ({_e(_seed_note(board))}).</p>"
        )
        rows = []
        for method in board.methods:
            cells = [(_e(fmt_cell(board.overall.get((method, m)))), method in board.best(m)) for m in metrics]
            rows.append((_e(method), cells + [(_run_links(board, method), False)]))
        parts.append(_html_table("overall", header, rows))
    else:
        parts.append("<p>No results stored yet.</p>")
    for w in board.warnings():
        parts.append(f'<p class="warn">warning: {_e(w)}</p>')

    parts.append(f"<h2>{_e(SOURCE)}</h2>")
    parts.append(
        _html_table(
            "reported",
            ["Method"] + [f"{m} {'↑' if REPORTED_HIGHER_IS_BETTER[m] else '↓'}" for m in REPORTED_METRICS],
            [(_e(r.method), [(_e(fmt_value(r.values[m])), False) for m in REPORTED_METRICS]) for r in REPORTED_ROWS],
            css_class="reported",
        )
    )

    if board.methods:
        chart_metrics = [m for m in CHART_METRICS if m in metrics]
        parts.append('<h2>Charts</h2><div class="charts">')
        for name in chart_metrics:
            png = charts_mod.bar_chart_png(board, name)
            if png:
                parts.append(f'<img alt="{_e(name)} bar chart" src="data:image/png;base64,{png}">')
        for name in chart_metrics:
            png = charts_mod.heatmap_png(board, name)
            if png:
                parts.append(f'<img alt="{_e(name)} task x method heat map" src="data:image/png;base64,{png}">')
        parts.append("</div>")

    if board.methods:
        parts.append("<h2>Per task</h2>")
        art_by_key: dict[tuple[str, str], list[Mapping]] = {}
        for a in artefacts:
            art_by_key.setdefault((a["method"], a["task"]), []).append(a)
        for task in board.tasks:
            hashes = ", ".join(sorted(h[:12] for h in board.bundle_hashes.get(task, ())))
            parts.append(f'<h3 id="task-{_e(task)}">{_e(task)} <small>(bundle {_e(hashes)})</small></h3>')
            rows = []
            for method in board.methods:
                if (method, task) not in board.seeds:
                    continue
                cells = [(_e(fmt_cell(board.per_task.get((method, task, m)))), method in board.best(m, task)) for m in metrics]
                links = []
                for a in art_by_key.get((method, task), []):
                    rel = os.path.relpath(a["path"], base_dir) if os.path.isabs(a["path"]) else a["path"]
                    links.append(f'<a href="{_e(rel)}">{_e(a["kind"])} s{_e(a["seed"])}</a>')
                rows.append((_e(method), cells + [(" ".join(links), False)]))
            parts.append(_html_table(f"task-table-{task}", ["Method"] + _header(board, metrics) + ["Artefacts"], rows))

    if failed_jobs:
        parts.append(f"<h2>Failed jobs ({len(failed_jobs)})</h2><ul>")
        for j in failed_jobs:
            parts.append(f"<li>{_e(j['method'])} / {_e(j['task'])} / seed {_e(j['seed'])}<pre>{_e(j.get('error') or '')}</pre></li>")
        parts.append("</ul>")

    used = set().union(*board.run_ids.values()) | {j["run_id"] for j in failed_jobs if "run_id" in j}
    runs = [r for r in runs if r["id"] in used]
    if runs:
        parts.append("<h2>Runs behind these rows</h2>")
        for run in runs:
            versions = json.dumps(run.get("package_versions", {}), sort_keys=True)
            parts.append(
                f'<div id="run-{_e(run["id"])}"><h3>run {_e(run["id"])} ({_e(run["status"])})</h3>'
                f"<p>command: <code>{_e(run['command'])}</code><br>code version: "
                f"<code>{_e(run['code_version'])}</code><br>host: {_e(run['host'])}, started "
                f"{_e(run['started_at'])}, finished {_e(run.get('finished_at') or '-')}</p>"
                f"<pre>{_e(versions)}</pre></div>"
            )
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(
    out_dir: str | os.PathLike,
    board: Leaderboard,
    runs: Sequence[Mapping] = (),
    artefacts: Sequence[Mapping] = (),
    failed_jobs: Sequence[Mapping] = (),
    title: str = "zerohoi leaderboard",
) -> dict[str, Path]:
    """Write ``leaderboard.md`` and ``index.html`` into ``out_dir`` (atomically, each)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md_path, html_path = out / "leaderboard.md", out / "index.html"
    atomic_write_text(md_path, markdown(board, failed_jobs=failed_jobs) + "\n")
    atomic_write_text(html_path, html_report(board, runs, artefacts, failed_jobs, base_dir=out, title=title))
    return {"markdown": md_path, "html": html_path}
