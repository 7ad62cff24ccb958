"""The report (python -m uam_torchrl.report) on tiny sweeps made here: tables, figures, dashboard,
failed jobs and bad input."""

from __future__ import annotations

import json
import math
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

from uam_torchrl.report import ReportError, build_report
from uam_torchrl.report.__main__ import main as report_main
from uam_torchrl.report.compact import compact_report
from uam_torchrl.report.compact import main as compact_main
from uam_torchrl.report.paper import display_name
from uam_torchrl.report.runs import discover, group_settings
from uam_torchrl.report.stats import Estimate

ROOT = Path(__file__).resolve().parents[1]
# 20-step episodes (600 s, not the paper's 120 steps): every table, figure, page and GIF of the report is
# still drawn from real runs, for a sixth of the simulation and of the GIF frames.
SMOKE = ["train=smoke", "logger=csv", "eval.episodes=3", "eval.num_envs=3", "env.episode_length_s=600"]
T_975_ONE_DOF = 12.706  # Student's t, two-sided 95 %, 1 degree of freedom (two seeds)


def sweep(directory: Path, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "run.py"), "-m", *SMOKE, *overrides, f"hydra.sweep.dir={directory}"],
        capture_output=True,
        text=True,
        cwd=directory.parent,
    )


@pytest.fixture(scope="module")
def smoke_sweep(tmp_path_factory) -> Path:
    """2 algorithms × 2 seeds × both observabilities, through run.py -m like a user's sweep."""
    directory = tmp_path_factory.mktemp("sweeps") / "smoke"
    done = sweep(directory, "algo=commnet_ctde,monte_carlo", "seed=0,1", "obs=pomdp,fomdp")
    assert done.returncode == 0, done.stderr[-3000:]
    return directory


@pytest.fixture(scope="module")
def report(smoke_sweep, tmp_path_factory):
    return build_report(smoke_sweep, tmp_path_factory.mktemp("report"))


def test_the_evaluations_are_written_in_marl_evals_layout(report):
    """environment -> task -> algorithm -> run -> step -> metric lists, as marl-eval reads them."""
    data = json.loads((report.out_dir / "marl_eval.json").read_text())
    assert list(data) == ["uam_torchrl"]
    tasks = data["uam_torchrl"]
    assert sorted(tasks) == ["dallas_fomdp", "dallas_pomdp"]
    assert sorted(tasks["dallas_pomdp"]) == ["commnet_ctde", "monte_carlo"]
    for run in report.runs:
        entry = tasks[f"dallas_{run.obs}"][run.label][f"seed_{run.seed}"]
        assert set(entry) == {"step_0", "absolute_metrics"}
        step = entry["step_0"]
        assert isinstance(step["step_count"], int) and (step["step_count"] > 0) == (run.algo != "monte_carlo")
        assert entry["absolute_metrics"]["services"] == step["services"]
        assert len(step["services"]) == run.metrics["episodes"]
        for metric in ("return", "services", "share_of_demand_served"):
            assert len(step[metric]) == len(step["services"])
        # one value: the episodes' services average to the run's services per episode
        assert abs(sum(step["services"]) / len(step["services"]) - run.metrics["services_per_episode"]) < 1e-6


def test_report_writes_every_table_and_figure(report, smoke_sweep):
    text = report.results_md.read_text()
    for title in ("Table ①", "Table ②", "Table ③", "Table ④", "Table ⑤", "Table ⑥", "## Claims"):
        assert title in text
    keys = {figure.key for figure in report.figures}
    for number in ("fig04", "fig05", "fig06", "fig07", "fig08", "fig09", "fig10", "fig11", "fig12", "fig13"):
        assert any(key.startswith(number) for key in keys), number
    for figure in report.figures:
        assert figure.png.stat().st_size > 5_000 and figure.png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert figure.pdf.read_bytes()[:5] == b"%PDF-"
        assert f"({figure.png.relative_to(report.out_dir).as_posix()})" in text
    assert len(report.runs) == 8 and not report.failed
    pages = list((report.out_dir / "runs").glob("*.html"))
    assert len(pages) == 8
    for html in pages:  # each run page shows its evaluation episode 0 as a GIF
        assert "<img alt='evaluation episode 0' src='data:image/gif;base64,R0lGOD" in html.read_text(), html.name
    assert report.index_html.is_file()


def test_a_compact_report_holds_results_md_index_html_marl_eval_json_and_pngs_only(report, smoke_sweep, tmp_path):
    out = tmp_path / "compact"
    (out / "runs").mkdir(parents=True)
    (out / "runs" / "old_run.html").write_text("from an earlier full report")
    compact = build_report(smoke_sweep, out, compact=True)
    held = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert held == sorted(
        ["results.md", "index.html", "marl_eval.json", *(f"figures/{f.png.name}" for f in compact.figures)]
    )
    assert all(f.pdf is None for f in compact.figures) and "PDF" not in compact.results_md.read_text()
    assert "href='runs/" not in compact.index_html.read_text() and not (out / "runs").exists()
    # the same tables as the full report, and every run still listed
    full, small = report.results_md.read_text(), compact.results_md.read_text()
    assert full.split("## Figures")[0].split("\n", 4)[4] == small.split("## Figures")[0].split("\n", 4)[4]
    assert all(run.name in compact.index_html.read_text() for run in compact.runs)


def test_a_full_report_compacted_in_place_is_the_compact_report_of_its_runs(smoke_sweep, tmp_path, capsys):
    out = tmp_path / "report"
    build_report(smoke_sweep, out)
    assert len(list((out / "runs").glob("*.html"))) == 8 and list((out / "figures").glob("*.pdf"))
    assert compact_main([str(out)]) == 0 and "deleted" in capsys.readouterr().out
    compacted = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert not (out / "runs").exists() and not any(name.endswith(".pdf") for name in compacted)
    build_report(smoke_sweep, out, compact=True)  # what --compact writes from the same runs, same --out
    for name in ("results.md", "index.html"):
        assert (out / name).read_bytes() == compacted[name], name
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == sorted(compacted)
    assert compact_report(out) == [] and (out / "results.md").read_bytes() == compacted["results.md"]  # idempotent
    assert compact_main([str(tmp_path / "elsewhere")]) == 2
    assert "is not a report directory: no results.md and no index.html there" in capsys.readouterr().err


def _row(text: str, name: str) -> list[str]:
    """The cells of the first row of ``text``'s table section starting with ``name``."""
    for line in text.splitlines():
        if line.startswith(f"| {name} |"):
            return [cell.strip() for cell in line.strip("|").split("|")]
    raise AssertionError(f"no row {name!r}")


def _expected(values: list[float], digits: int) -> str:
    """Mean ± 95 % CI, recomputed here from the runs' metrics.json files."""
    mean = statistics.fmean(values)
    half = T_975_ONE_DOF * statistics.stdev(values) / math.sqrt(len(values))
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def test_results_md_values_match_the_runs_metrics(report, smoke_sweep):
    metrics = [json.loads(p.read_text()) for p in smoke_sweep.rglob("metrics.json")]
    service_section = report.results_md.read_text().split("### Table ③")[1].split("### Table ④")[0]
    variance_section = report.results_md.read_text().split("### Table ④")[1].split("### Table ⑤")[0]
    for algo in ("commnet_ctde", "monte_carlo"):
        pomdp = [m for m in metrics if m["algo"] == algo and m["obs"] == "pomdp"]
        assert len(pomdp) == 2
        row = _row(service_section, display_name(algo))
        assert row[1] == _expected([m["services_per_episode"] for m in pomdp], 2)
        # Beside the paper's numbers, landings and types count the start pad, as the paper does.
        assert row[3] == _expected([m["landings_per_agent_incl_start"] for m in pomdp], 3)
        assert row[5] == _expected([m["vertiport_types_per_agent_incl_start"] for m in pomdp], 3)
        assert row[7] == "2"
        variance_row = _row(variance_section, display_name(algo))
        assert variance_row[1] == _expected([m["per_agent_variance"]["services"] for m in pomdp], 3)
    # Monte Carlo does not train: its Table ① reward is its evaluation reward.
    table1 = report.results_md.read_text().split("### Table ①")[1].split("### Table ②")[0]
    for column, obs in ((1, "pomdp"), (3, "fomdp")):
        runs = [m for m in metrics if m["algo"] == "monte_carlo" and m["obs"] == obs]
        assert _row(table1, display_name("monte_carlo"))[column] == _expected(
            [m["reward_per_episode"] for m in runs], 2
        )


def test_claims_are_each_given_a_verdict(report):
    verdicts = {claim.claim: claim.verdict for claim in report.claims}
    assert len(verdicts) >= 5
    assert set(verdicts.values()) <= {"holds", "does not hold", "inconclusive", "not checked"}
    # hybrid, dnn, iac and dqn are not in this sweep: the ordering cannot be checked, and says so.
    ordering = next(c for c in report.claims if c.claim.startswith("Ordering"))
    assert ordering.verdict == "not checked" and "hybrid" in ordering.evidence


def test_claims_the_runs_cannot_check_are_listed_apart_from_the_verdicts(report):
    """A claim the runs cannot check is one line under "Not checked here", with what it needs,
    in results.md and the dashboard; the verdict table holds only the claims the runs decide."""
    unchecked = [c for c in report.claims if c.verdict == "not checked"]
    checked = [c for c in report.claims if c.verdict != "not checked"]
    assert unchecked and checked
    claims_section = report.results_md.read_text().split("## Claims")[1].split("## Tables")[0]
    table, listed = claims_section.split(f"Not checked here ({len(unchecked)}):")
    assert "**not checked**" not in table
    for claim in checked:
        assert f"| {claim.claim} | **{claim.verdict}** |" in table
    for claim in unchecked:
        assert f"- {claim.claim}: {claim.evidence}" in listed
    page = report.index_html.read_text()
    assert ">not checked<" not in page and f"Not checked here ({len(unchecked)}):" in page


def test_dashboard_pages_are_self_contained(report):
    pages = [report.index_html, *(report.out_dir / "runs").glob("*.html")]
    for page in pages:
        text = page.read_text()
        for needle in ("http://", "https://", "//cdn", "@import", "url("):
            assert needle not in text, (page, needle)
    assert all(figure.key in report.index_html.read_text() for figure in report.figures)


def _chromium() -> str:
    """A Chromium that is on this machine (`make install-browser` installs Debian's). Without one the
    browser tests skip and say so; CI sets UAM_REQUIRE_BROWSER=1 after installing it, so there a
    missing browser fails instead of skipping."""
    found = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if found:
        return found
    reason = "no chromium on PATH: `make install-browser` installs one (Debian's package chromium)"
    if os.environ.get("UAM_REQUIRE_BROWSER", "") not in ("", "0"):
        pytest.fail(f"UAM_REQUIRE_BROWSER is set but {reason}")
    pytest.skip(reason)


def _headless(chromium: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-quic",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--disable-extensions",
        f"--user-data-dir={profile}",
    ]
    return subprocess.run([chromium, *flags, *args], capture_output=True, text=True, timeout=180)


def _page_requests(net_log: Path) -> list[str]:
    """URLs a page asked for, from a Chromium net log. The browser's own background requests
    (update checks, clock, accounts: initiator 'not an origin') are not the page's."""
    text = net_log.read_text().rstrip()
    if not text.endswith("}"):  # a log cut short at exit still holds whole events
        text = text.rstrip(",") + "]}"
    urls = []
    for event in json.loads(text).get("events", []):
        params = event.get("params") or {}
        if "url" in params and "initiator" in params and params["initiator"] != "not an origin":
            urls.append(params["url"])
    return urls


def _external(urls: list[str]) -> list[str]:
    return [u for u in urls if not u.startswith(("file:", "data:", "about:", "chrome:"))]


def test_the_request_check_sees_a_page_that_reaches_out(tmp_path):
    """Control for the next test: an external image on a page is caught in the net log."""
    page = tmp_path / "leaky.html"
    page.write_text("<html><body><p>leak</p><img src='http://127.0.0.1:9/probe.png'></body></html>")
    net_log = tmp_path / "net.json"
    _headless(_chromium(), tmp_path / "profile", f"--log-net-log={net_log}", "--dump-dom", page.as_uri())
    assert any("127.0.0.1:9/probe.png" in u for u in _external(_page_requests(net_log)))


def test_dashboard_opens_in_a_headless_browser(report, tmp_path):
    chromium = _chromium()
    url = report.index_html.resolve().as_uri()
    shot, net_log = tmp_path / "index.png", tmp_path / "net.json"
    done = _headless(
        chromium,
        tmp_path / "profile-a",
        f"--screenshot={shot}",
        "--window-size=1280,2400",
        f"--log-net-log={net_log}",
        url,
    )
    assert shot.is_file(), done.stderr[-2000:]
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)
    assert pixels.std() > 0.05, "the screenshot is blank"
    requests = _page_requests(net_log)
    assert not _external(requests), f"the page made requests: {_external(requests)}"

    dom = _headless(chromium, tmp_path / "profile-b", "--dump-dom", "--virtual-time-budget=2000", url).stdout
    for algo in ("commnet_ctde", "monte_carlo"):
        assert display_name(algo) in dom.replace("&amp;", "&")
    run_page = next((report.out_dir / "runs").glob("*commnet_ctde_pomdp*.html"))
    dom = _headless(
        chromium, tmp_path / "profile-c", "--dump-dom", "--virtual-time-budget=2000", run_page.resolve().as_uri()
    ).stdout
    assert "step 0 / " in dom, "the episode viewer's script did not run"


@pytest.mark.slow
def test_a_failed_job_is_named_and_the_others_reported(tmp_path):
    directory = tmp_path / "sweep"
    done = sweep(directory, "algo=monte_carlo", "env.battery.initial_soc=1.0,1.5", "obs=pomdp")
    assert done.returncode == 1  # Hydra runs every job, then reports the failure: one line naming it
    assert (
        done.stderr.strip().splitlines()[-1].startswith("run.py: error: env.battery.initial_soc = 1.5 is not allowed")
    )
    runs, failed = discover(directory)
    assert len(runs) == 1 and len(failed) == 1
    assert "initial_soc" in failed[0].reason and (failed[0].path / "error.txt").is_file()
    cli = subprocess.run(  # --compact: the same results.md and index.html, without the PDFs and run pages
        [sys.executable, "-m", "uam_torchrl.report", str(directory), "--out", str(tmp_path / "r"), "--compact"],
        capture_output=True,
        text=True,
    )
    assert cli.returncode == 1
    assert failed[0].name in cli.stderr and "initial_soc" in cli.stderr
    results = (tmp_path / "r" / "results.md").read_text()
    assert failed[0].name in results and "| Monte Carlo |" in results
    assert failed[0].name in (tmp_path / "r" / "index.html").read_text()


@pytest.mark.slow
def test_submitit_local_launcher_runs_a_smoke_sweep(tmp_path):
    directory = tmp_path / "submitit"
    done = sweep(
        directory,
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        "eval.video=false",  # the launcher is what this checks, not the GIF
        "algo=monte_carlo",
        "seed=0,1",
        "obs=pomdp",
    )
    assert done.returncode == 0, done.stderr[-3000:]
    runs, failed = discover(directory)
    assert sorted(run.seed for run in runs) == [0, 1] and not failed
    assert (directory / ".submitit").is_dir()


def test_an_empty_directory_is_a_clear_error(tmp_path, capsys):
    """The command's main() in this process: its exit status 2 and the message naming the directory
    (that `python -m uam_torchrl.report` exits with main()'s status, test_a_failed_job_... checks)."""
    with pytest.raises(ReportError, match=f"no finished runs under {tmp_path}"):
        build_report(tmp_path)
    with pytest.raises(ReportError, match="does not exist"):
        build_report(tmp_path / "nowhere")
    assert report_main([str(tmp_path)]) == 2 and str(tmp_path) in capsys.readouterr().err


def test_a_corrupt_metrics_file_is_named(smoke_sweep, tmp_path):
    copy = tmp_path / "sweep"
    shutil.copytree(smoke_sweep, copy)
    broken = next(copy.rglob("metrics.json"))
    broken.write_text('{"algo": "dnn", "services_per_')
    with pytest.raises(ReportError, match=str(broken)):
        build_report(copy, tmp_path / "r")
    broken.write_text('{"algo": "dnn"}')
    with pytest.raises(ReportError, match="lacks obs"):
        build_report(copy, tmp_path / "r")


def test_a_seed_read_twice_counts_once(smoke_sweep):
    runs, _ = discover(smoke_sweep)
    settings, notes = group_settings(runs + runs[:1])
    assert sum(len(s.runs) for s in settings.values()) == len(runs) and len(notes) == 1


def test_estimate_is_the_t_interval():
    estimate = Estimate.of([1.0, 2.0, 3.0])
    assert estimate.mean == 2.0 and estimate.n == 3
    assert estimate.half_width == pytest.approx(4.303 * 1.0 / math.sqrt(3))
    assert Estimate.of([5.0]).format() == "5.00 (1 seed)" and Estimate.of([]).format() == "–"


def test_runs_of_different_settings_never_share_a_row(smoke_sweep, tmp_path):
    copy = tmp_path / "sweep"
    shutil.copytree(smoke_sweep, copy)
    run_dir = next(copy.glob("*_commnet_ctde_pomdp_seed1"))
    config = run_dir / "config.yaml"
    assert "lr_actor: 0.0001" in config.read_text()
    config.write_text(config.read_text().replace("lr_actor: 0.0001", "lr_actor: 0.5"))
    with pytest.raises(ReportError, match=r"differ in trainer.lr_actor \(0.0001 vs 0.5\)"):
        build_report(copy, tmp_path / "r")


def test_overlapping_sources_read_each_run_once(smoke_sweep, tmp_path):
    """compact: which runs are read is decided before any figure; the PDFs and run pages add nothing here."""
    sources = [smoke_sweep, next(smoke_sweep.glob("*_monte_carlo_pomdp_seed0"))]
    report = build_report(sources, tmp_path / "r", compact=True)
    assert len(report.runs) == 8 and len({run.path for run in report.runs}) == 8


def test_relative_sources_are_named_from_their_common_parent(smoke_sweep, tmp_path, monkeypatch):
    """`python -m uam_torchrl.report multirun/x/a multirun/x/b`: relative paths, as users type them
    (compact: the names are given before any figure is drawn)."""
    monkeypatch.chdir(smoke_sweep.parent)
    runs = sorted(smoke_sweep.glob("*_seed0"))[:2]
    report = build_report([Path(smoke_sweep.name) / run.name for run in runs], tmp_path / "r", compact=True)
    assert sorted(run.name for run in report.runs) == sorted(run.name for run in runs)  # relative to the sweep


def test_a_missing_step_file_leaves_a_placeholder_and_a_note(smoke_sweep, tmp_path):
    """compact: every figure is still drawn (as PNG), the missing file's placeholder among them."""
    copy = tmp_path / "sweep"
    shutil.copytree(smoke_sweep, copy)
    for steps in copy.glob("*_commnet_ctde_pomdp_seed0/eval_steps.csv.gz"):
        steps.unlink()
    report = build_report(copy, tmp_path / "r", compact=True)
    assert any("Fig. 7" in note and "eval_steps.csv.gz is missing" in note for note in report.notes)
    assert all(figure.png.is_file() for figure in report.figures)
    assert "eval_steps.csv.gz is missing" in report.results_md.read_text()


def test_the_directory_of_a_resume_call_is_not_a_run(tmp_path):
    resumed = tmp_path / "outputs" / "resume_call" / ".hydra"
    resumed.mkdir(parents=True)
    (resumed / "overrides.yaml").write_text("- resume=outputs/earlier_run\n")
    with pytest.raises(ReportError, match="no finished runs"):
        discover(tmp_path / "outputs")
    (resumed / "overrides.yaml").write_text("- seed=3\n")
    with pytest.raises(ReportError, match="1 run directories have no metrics.json"):
        discover(tmp_path / "outputs")


def test_a_trained_setting_beyond_the_paper_gets_its_own_trajectories(smoke_sweep, tmp_path):
    """compact: the figure keys and results.md are those of the full report, without its PDFs and pages."""
    copy = tmp_path / "sweep"
    shutil.copytree(smoke_sweep, copy)
    for path in copy.glob("*_commnet_ctde_*/metrics.json"):
        metrics = json.loads(path.read_text())
        path.write_text(json.dumps({**metrics, "label": "commnet_ctde (variant)"}))
    report = build_report(copy, tmp_path / "r", compact=True)
    assert "fig07x_trajectories_commnet_ctde_variant" in {figure.key for figure in report.figures}
    assert "| CommNet + CTDE (proposed) (variant) |" in report.results_md.read_text()


def test_the_operations_table_shows_the_counters_only_where_an_operation_ran(tmp_path):
    """Table 9: the reserve's and capacity's counters per setting, mean over seeds; no table for a
    sweep whose runs all count 0 (every operation off)."""
    from uam_torchrl.report.runs import Run, Setting
    from uam_torchrl.report.tables import OPERATIONS_COLUMNS, operations_table

    def run(seed, diversions, charger_min):
        metrics = {"algo": "greedy", "obs": "pomdp", "seed": seed, "services_per_episode": 1.0}
        metrics.update({key: 0.0 for key, _, _ in OPERATIONS_COLUMNS})
        metrics.update(diversions_per_episode=diversions, charger_wait_min_per_episode=charger_min)
        return Run(tmp_path / str(seed), str(seed), metrics)

    table = operations_table({("greedy", "pomdp"): Setting("greedy", "pomdp", [run(0, 2.0, 30.0), run(1, 4.0, 50.0)])})
    (row,) = table.rows
    assert row[2].startswith("3.00") and row[6].startswith("40.0") and row[-1] == "2"
    assert operations_table({("greedy", "pomdp"): Setting("greedy", "pomdp", [run(0, 0.0, 0.0)])}) is None
