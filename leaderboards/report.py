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

FLOORS = ("zero-action", "random")
"""Sanity floors: they show what tracking adds, and are never marked best (a method that drops
the object at once has no hand-object overlap, so it would win IV)."""

NOT_COMPLETED = "†"
THUMBNAIL_FRAMES = 4


def _success(board: Leaderboard, method: str, task: str | None) -> float | None:
    if "success" not in board.metric_names:
        return None
    cell = board.overall.get((method, "success")) if task is None else board.per_task.get((method, task, "success"))
    return None if cell is None else cell.mean


def completed(board: Leaderboard, method: str, task: str | None = None) -> bool:
    """Whether ``method`` completed the task (overall: any task) in at least one seed; a method
    without an episode outcome (the reference, imported motions) has nothing to fail."""
    success = _success(board, method, task)
    return success is None or success > 0


def best(board: Leaderboard, metric: str, task: str | None = None) -> set[str]:
    """The methods to mark best for ``metric``: the best mean among those that are no floor and
    completed the task (:func:`completed`); nothing when fewer than two methods have a value or
    all values tie."""
    cells = {m: (board.overall.get((m, metric)) if task is None else board.per_task.get((m, task, metric))) for m in board.methods}
    means = {m: c.mean for m, c in cells.items() if c is not None and c.mean is not None}
    if len(means) < 2 or len(set(means.values())) == 1:
        return set()
    ranked = {m: v for m, v in means.items() if m not in FLOORS and completed(board, m, task)}
    if not ranked:
        return set()
    target = max(ranked.values()) if board.meta(metric).higher_is_better else min(ranked.values())
    return {m for m, v in ranked.items() if v == target}


def _cell_text(board: Leaderboard, method: str, metric: str, task: str | None) -> str:
    cell = board.overall.get((method, metric)) if task is None else board.per_task.get((method, task, metric))
    text = fmt_cell(cell)
    if metric != "success" and text != "n/a" and not completed(board, method, task):
        text += f" {NOT_COMPLETED}"
    return text


def _legend(board: Leaderboard) -> str:
    return (
        f"Bold: best among the methods that completed the task (success > 0 in a seed); {NOT_COMPLETED}: did not complete it, "
        f"not ranked; the floors {' and '.join(FLOORS)} are never ranked."
    )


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
                text = _cell_text(board, method, name, None)
                cells.append(f"**{text}**" if method in best(board, name) else text)
            rows.append([method] + cells)
        lines += _md_table(["Method"] + _header(board, metrics), rows) + ["", _legend(board), ""]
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
                    text = _cell_text(board, method, name, task)
                    cells.append(f"**{text}**" if method in best(board, name, task) else text)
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
.scroll{max-width:100%;overflow-x:auto}
.thumbs{display:flex;flex-wrap:wrap;gap:.8em}
figure{margin:0}
figcaption{font-size:.85em;color:#555}
.legend{font-size:.9em;color:#555}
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
    # Wide tables scroll inside their own box instead of widening the page.
    return f'<div class="scroll"><table id="{_e(table_id)}"{cls}><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table></div>'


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
    thumbnails: Mapping[tuple[str, str], str] | None = None,
) -> str:
    """A self-contained HTML page; artefact links are made relative to ``base_dir``;
    ``thumbnails`` maps (method, task) to a base64 PNG contact sheet (:func:`thumbnails_of`)."""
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
            cells = [(_e(_cell_text(board, method, m, None)), method in best(board, m)) for m in metrics]
            rows.append((_e(method), cells + [(_run_links(board, method), False)]))
        parts.append(_html_table("overall", header, rows))
        parts.append(f'<p class="legend">{_e(_legend(board))}</p>')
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
                cells = [(_e(_cell_text(board, method, m, task)), method in best(board, m, task)) for m in metrics]
                links = []
                for a in art_by_key.get((method, task), []):
                    rel = os.path.relpath(a["path"], base_dir) if os.path.isabs(a["path"]) else a["path"]
                    links.append(f'<a href="{_e(rel)}">{_e(a["kind"])} s{_e(a["seed"])}</a>')
                rows.append((_e(method), cells + [(" ".join(links), False)]))
            parts.append(_html_table(f"task-table-{task}", ["Method"] + _header(board, metrics) + ["Artefacts"], rows))
            sheets = [(m, (thumbnails or {}).get((m, task))) for m in board.methods]
            figures = [
                f'<figure><img alt="{_e(m)} on {_e(task)}, contact sheet" src="data:image/png;base64,{png}">'
                f"<figcaption>{_e(m)}</figcaption></figure>"
                for m, png in sheets
                if png
            ]
            if figures:
                parts.append(f'<div class="thumbs" id="thumbs-{_e(task)}">{"".join(figures)}</div>')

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
    thumbnails: bool = True,
) -> dict[str, Path]:
    """Write ``leaderboard.md`` and ``index.html`` into ``out_dir`` (atomically, each), with a
    contact sheet per rollout artefact when ``thumbnails``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md_path, html_path = out / "leaderboard.md", out / "index.html"
    atomic_write_text(md_path, markdown(board, failed_jobs=failed_jobs) + "\n")
    sheets = thumbnails_of(artefacts) if thumbnails else {}
    atomic_write_text(html_path, html_report(board, runs, artefacts, failed_jobs, base_dir=out, title=title, thumbnails=sheets))
    return {"markdown": md_path, "html": html_path}


def thumbnails_of(artefacts: Sequence[Mapping], width: int = 200, height: int = 150) -> dict[tuple[str, str], str]:
    """A base64 PNG contact sheet (:data:`THUMBNAIL_FRAMES` frames, reference ghost) of the first
    seed's rollout per (method, task). A rollout that cannot be drawn (its task is not found, no
    offscreen GL) gets none: the report is still written, with its links."""
    import base64

    from baselines import view

    view.use_offscreen_gl()
    first: dict[tuple[str, str], Mapping] = {}
    for a in sorted((a for a in artefacts if a["kind"] == "rollout"), key=lambda a: a["seed"]):
        first.setdefault((a["method"], a["task"]), a)
    out = {}
    for key, a in first.items():
        try:
            scene = view.load_scene(a["path"])
            png = view.sheet_png(scene, width, height, ghost=scene.bundle is not None, count=THUMBNAIL_FRAMES)
        except Exception:  # one missing thumbnail must not cost the whole report
            continue
        out[key] = base64.b64encode(png).decode("ascii")
    return out
