import shutil

import pytest

from leaderboards import aggregate, report
from leaderboards.store import ResultRow

CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def _rows():
    out = []

    def add(method, task, seed, fs, iv, cp, bundle="hash-" + "0" * 12):
        out.extend(
            [
                ResultRow(1, method, task, seed, "FS", fs, "mm/frame", "FS@chois-v1", False, bundle),
                ResultRow(1, method, task, seed, "IV", iv, "cm^3", "IV@zerohoi-hand-v1", False, bundle),
                ResultRow(1, method, task, seed, "CP", cp, "%", "CP@chois-v1", True, bundle),
                ResultRow(1, method, task, seed, "MPJPE", 10.0, "mm", "MPJPE@zerohoi-v1", False, bundle),
            ]
        )

    add("kinematic", "BoxHold", 0, 1.0, None, 80.0)
    add("kinematic", "BoxHold", 1, 3.0, None, 90.0)
    add("kinematic", "Lift", 0, 2.0, None, 100.0)
    add("kinematic", "Lift", 1, 4.0, None, 100.0)
    add("pd-playback", "BoxHold", 0, 0.5, 0.25, 95.0)
    add("pd-playback", "BoxHold", 1, 0.5, 0.75, 95.0)
    add("pd-playback", "Lift", 0, 1.5, 0.5, 85.0)
    add("pd-playback", "Lift", 1, 1.5, 0.5, 85.0)
    add("kinematic", "Walk", 0, 9.0, None, 0.0)
    return out


def test_overall_is_over_common_tasks_with_seed_std():
    board = aggregate.build(_rows())
    assert board.common_tasks == ["BoxHold", "Lift"] and board.tasks == ["BoxHold", "Lift", "Walk"]
    assert board.metric_names == ["FS", "IV", "CP", "MPJPE"]
    # kinematic FS: per-seed means over BoxHold and Lift are (1+2)/2 = 1.5 and (3+4)/2 = 3.5.
    fs = board.overall[("kinematic", "FS")]
    assert fs.mean == pytest.approx(2.5) and fs.std == pytest.approx(2**0.5) and fs.n == 2
    assert board.per_task[("kinematic", "BoxHold", "CP")].mean == pytest.approx(85.0)
    assert board.per_task[("kinematic", "BoxHold", "CP")].std == pytest.approx(50**0.5)
    assert board.overall[("kinematic", "IV")].mean is None
    assert board.overall[("pd-playback", "IV")].mean == pytest.approx(0.5)
    # kinematic CP per seed: (80+100)/2 = 90 and (90+100)/2 = 95; pd-playback: 90 for both seeds.
    cp = board.overall[("kinematic", "CP")]
    assert cp.mean == pytest.approx(92.5) and cp.std == pytest.approx(12.5**0.5)
    assert board.best("FS") == {"pd-playback"} and board.best("CP") == {"kinematic"}
    assert board.best("MPJPE") == set()  # everyone tied at 10 mm: nothing to mark
    assert board.best("FS", "BoxHold") == {"pd-playback"}
    assert board.best("IV") == set()  # only one method has IV: nothing to rank
    assert board.best("FS", "Walk") == set()


def test_markdown_separates_measured_and_reported_rows():
    text = report.markdown(
        aggregate.build(_rows()),
        metrics=["FS", "IV", "CP"],
        failed_jobs=[{"method": "ppo", "task": "Lift", "seed": 0, "error": "Traceback\nFileNotFoundError: policy"}],
    )
    measured, rest = text.split("## ZeroHOI paper, Table 1 (reported, not measured here)")
    reported, per_task = rest.split("## Per task")
    assert "Mean over the 2 task(s) that every listed method has results for: BoxHold, Lift" in measured
    assert "Left out of the mean (not every method has them): Walk." in measured
    assert "| kinematic | 2.50 ± 1.41 | n/a | **92.5 ± 3.54** |" in measured
    assert "| pd-playback | **1.00 ± 0.00** | 0.50 ± 0.18 | 90.0 ± 0.00 |" in measured
    assert "HOI-Diff" not in measured and "MPJPE" not in measured
    assert "| HOI-Diff | 3.50 | 0.40 | 78.4 |" in reported and "| ZeroHOI | 1.12 | 0.15 | 98.6 |" in reported
    assert "kinematic" not in reported
    assert "### Walk (bundle hash-0000000)" in per_task
    assert "ppo / Lift / seed 0: FileNotFoundError: policy" in per_task


def test_mixed_bundle_versions_are_flagged():
    rows = _rows() + [ResultRow(2, "ppo", "Lift", 0, "FS", 1.0, "mm/frame", "FS@chois-v1", False, "other-hash")]
    board = aggregate.build(rows)
    assert any("task Lift: results come from 2 different bundle versions" in w for w in board.warnings())
    assert "> warning: task Lift" in report.markdown(board)


def test_a_metric_whose_rows_mix_definitions_is_not_ranked():
    # pd-playback has the better IV under v1 (0.5 against ppo's 9.0 cm^3 under v2); mixing the two
    # definitions must neither bold a method nor hide the warning.
    rows = _rows() + [
        ResultRow(2, "ppo", task, seed, metric, value, unit, definition, hib, "hash-" + "0" * 12)
        for task in ("BoxHold", "Lift")
        for seed in (0, 1)
        for metric, value, unit, definition, hib in (
            ("FS", 0.1, "mm/frame", "FS@chois-v1", False),
            ("IV", 9.0, "cm^3", "IV@zerohoi-hand-v2", False),
            ("CP", 99.0, "%", "CP@chois-v1", True),
        )
    ]
    board = aggregate.build(rows)
    assert board.best("IV") == set() and board.best("IV", "Lift") == set()
    assert board.best("FS") == {"ppo"}  # a metric with one definition is still ranked
    assert any("metric IV: rows mix definitions IV@zerohoi-hand-v1, IV@zerohoi-hand-v2; not ranked" in w for w in board.warnings())


def _browser():
    executable = shutil.which("chromium")
    if executable is None:
        pytest.skip(
            "Debian's chromium is not installed: run `apt-get install -y chromium` "
            "(.ci/run installs it) to test the HTML report in a headless browser"
        )
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright (test extra) not installed")
    return executable, sync_api


def test_html_report_loads_in_headless_chromium_without_errors(tmp_path):
    executable, sync_api = _browser()
    rows = _rows()
    video = tmp_path / "videos" / "pd.mp4"
    video.parent.mkdir()
    video.write_bytes(b"\0")
    artefacts = [{"kind": "video", "path": str(video), "method": "pd-playback", "task": "Lift", "seed": 0, "run_id": 1}]
    runs = [
        {
            "id": 1,
            "status": "complete",
            "command": "zerohoi benchmark --tasks BoxHold,Lift",
            "code_version": "0.1.0+gabc",
            "host": "h",
            "started_at": "t0",
            "finished_at": "t1",
            "package_versions": {"mujoco": "4.0.1"},
        }
    ]
    paths = report.write_report(tmp_path / "report", aggregate.build(rows), runs, artefacts)
    html = paths["html"].read_text()
    assert "http://" not in html and "https://" not in html
    errors = []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: errors.append(f"request failed: {r.url}"))
            page.goto(paths["html"].as_uri(), wait_until="load")
            overall = page.locator("#overall tbody tr")
            assert overall.count() == 2
            assert overall.nth(0).locator("td").first.inner_text() == "kinematic"
            best = overall.nth(1).locator("td.best").all_inner_texts()
            assert best == ["1.00 ± 0.00"]  # FS only: IV has no rival, MPJPE is a tie
            assert page.locator("#reported tbody tr").count() == 4
            assert page.locator("#task-table-Walk tbody tr").count() == 1
            images = page.locator("img")
            assert images.count() == 6  # bar chart + heat map for FS, IV, CP (MPJPE: tables only)
            widths = images.evaluate_all("imgs => imgs.map(i => i.complete ? i.naturalWidth : 0)")
            assert all(w > 100 for w in widths)
            link = page.locator("#task-table-Lift a")
            assert link.get_attribute("href") == "../videos/pd.mp4"
            assert page.locator("#run-1 code").first.inner_text() == "zerohoi benchmark --tasks BoxHold,Lift"
        finally:
            browser.close()
    assert errors == []


def _dropping_rows():
    """tracker completes the task; drop (and the random floor) let the box fall: no hand in it."""
    out = []
    for method, iv, cp, success in (("tracker", 3.0, 90.0, 100.0), ("drop", 0.0, 10.0, 0.0), ("random", 0.0, 5.0, 0.0)):
        for metric, value, unit, hib in (("IV", iv, "cm^3", False), ("CP", cp, "%", True), ("success", success, "%", True)):
            out.append(ResultRow(1, method, "BoxHold", 0, metric, value, unit, f"{metric}@v1", hib, "h" * 12))
    return out


def test_best_is_only_among_methods_that_completed_the_task():
    board = aggregate.build(_dropping_rows())
    assert board.best("IV") == {"drop", "random"}  # the raw ranking crowns the methods that dropped the box
    assert report.best(board, "IV") == {"tracker"} and report.best(board, "IV", "BoxHold") == {"tracker"}
    assert report.best(board, "success") == {"tracker"}
    text = report.markdown(board, metrics=["IV", "CP", "success"])
    assert "| tracker | **3.00** | **90.0** | **100.0** |" in text
    assert f"| drop | 0.00 {report.NOT_COMPLETED} | 10.0 {report.NOT_COMPLETED} | 0.00 |" in text


def test_wide_report_fits_1280_px_with_thumbnails(tmp_path):
    executable, sync_api = _browser()
    from zerohoi_env.tasks import load_task

    rows = _dropping_rows()
    for k in range(14):  # more metric columns than fit 1280 px
        rows += [ResultRow(1, m, "BoxHold", 0, f"extra_metric_{k}", 1.0 + k, "mm", "x@v1", False, "h" * 12) for m in ("tracker", "drop")]
    rollout = load_task("BoxHold").reference.replace(meta={"task": "BoxHold"}).save(tmp_path / "rollouts" / "tracker-s0.npz")
    artefacts = [{"kind": "rollout", "path": str(rollout), "method": "tracker", "task": "BoxHold", "seed": 0, "run_id": 1}]
    paths = report.write_report(tmp_path / "report", aggregate.build(rows), [], artefacts)
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto(paths["html"].as_uri(), wait_until="load")
            assert page.evaluate("document.documentElement.scrollWidth") <= 1280  # the page itself never scrolls sideways
            boxes = page.locator(".scroll").evaluate_all("els => els.map(e => [e.scrollWidth, e.clientWidth])")
            assert any(scroll > client for scroll, client in boxes)  # the wide table scrolls inside its box
            thumb = page.locator("#thumbs-BoxHold img")
            assert thumb.count() == 1 and thumb.evaluate("i => i.naturalWidth") == 4 * 200  # 4 frames of 200 px
            page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
        finally:
            browser.close()
    shot = __import__("cv2").imread(str(tmp_path / "report.png"))
    assert shot.shape[1] == 1280
