"""A self-contained offline dashboard: index.html and one page per run, opened from disk.

Everything a page shows is inside it (CSS, figures as data: URIs, the episode viewer's script and
data), so it needs no server and makes no request.
"""

from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path

import numpy as np

from uam_torchrl.report import paper
from uam_torchrl.report.claims import Claim, split_claims, unchecked_lines
from uam_torchrl.report.figures import Figure, vertiport_map
from uam_torchrl.report.runs import FailedRun, ReportError, Run
from uam_torchrl.report.tables import Table
from uam_torchrl.rundir import CONFIG, VIDEO_GIF

RUN_PAGES = "runs"  # folder of the per-run pages, beside index.html
INDEX_HTML = "index.html"
CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:0 auto;max-width:1200px;padding:1rem 2rem;
color:#222;background:#fff}
h1{font-size:1.6rem}h2{font-size:1.25rem;border-bottom:1px solid #ddd;padding-bottom:.2rem;margin-top:2rem}
h3{font-size:1.05rem}table{border-collapse:collapse;margin:.5rem 0 1rem;font-size:.85rem}
th,td{border:1px solid #ccc;padding:.25rem .5rem;text-align:left;vertical-align:top}th{background:#f3f3f3}
tr:nth-child(even) td{background:#fafafa}.note{color:#555;font-size:.85rem;max-width:70rem}
.holds{color:#0a7a2f;font-weight:bold}.fails{color:#b3261e;font-weight:bold}.inconclusive{color:#777;font-weight:bold}
figure{margin:1rem 0}figure img{max-width:100%;border:1px solid #eee}figcaption{font-size:.85rem;color:#444}
pre{background:#f6f6f6;padding:.5rem;overflow:auto;font-size:.8rem;max-height:30rem}
nav a{margin-right:1rem}.failed td{background:#fdecea!important}canvas{border:1px solid #ccc;background:#fcfcfc}
"""

VIEWER_JS = """
(function(){
const data = JSON.parse(document.getElementById('episode-data').textContent);
const canvas = document.getElementById('map'), ctx = canvas.getContext('2d');
const slider = document.getElementById('step'), label = document.getElementById('step-label');
const play = document.getElementById('play');
const half = data.half_width_m, size = canvas.width;
const px = x => (x + half) / (2 * half) * size, py = y => size - (y + half) / (2 * half) * size;
const colors = ['#1f77b4','#ff7f0e','#2ca02c','#d62728','#9467bd','#8c564b','#e377c2','#7f7f7f','#bcbd22','#17becf'];
function draw(t){
  ctx.clearRect(0, 0, size, size);
  ctx.fillStyle = '#000'; ctx.font = 'bold 12px sans-serif';
  data.vertiports.forEach(v => {
    ctx.fillRect(px(v.x_m)-4, py(v.y_m)-4, 8, 8); ctx.fillText(v.id + ' ' + v.name, px(v.x_m)+6, py(v.y_m)-6);
  });
  for (let j = 0; j < data.agents; j++) {
    ctx.strokeStyle = colors[j % 10]; ctx.globalAlpha = 0.5; ctx.beginPath();
    for (let s = 0; s <= t; s++) {
      const p = data.xy[s][j]; s ? ctx.lineTo(px(p[0]), py(p[1])) : ctx.moveTo(px(p[0]), py(p[1]));
    }
    ctx.stroke(); ctx.globalAlpha = 1;
    const p = data.xy[t][j], flying = data.altitude[t][j] > 0;
    ctx.fillStyle = colors[j % 10]; ctx.beginPath(); ctx.arc(px(p[0]), py(p[1]), flying ? 6 : 4, 0, 2 * Math.PI);
    flying ? ctx.fill() : ctx.stroke(); ctx.fillText(String(j + 1), px(p[0]) + 7, py(p[1]) + 12);
  }
  const energy = data.energy[t].map(e => e.toFixed(0)).join(', ');
  label.textContent = 'step ' + t + ' / ' + (data.xy.length - 1) + ' (' + (t * data.dt_s / 60).toFixed(1) +
    ' min); battery kWh by agent: ' + energy;
}
let timer = null;
slider.max = data.xy.length - 1;
slider.addEventListener('input', () => draw(+slider.value));
play.addEventListener('click', () => {
  if (timer) { clearInterval(timer); timer = null; play.textContent = 'play'; return; }
  play.textContent = 'pause';
  timer = setInterval(() => { slider.value = (+slider.value + 1) % (data.xy.length); draw(+slider.value); }, 120);
});
draw(0);
})();
"""


def _esc(value) -> str:
    return html.escape(str(value))


def _cell(text: str) -> str:
    escaped = _esc(text)
    return re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", escaped)


def table_html(table: Table) -> str:
    head = "".join(f"<th>{_esc(h)}</th>" for h in table.header)
    rows = "".join("<tr>" + "".join(f"<td>{_cell(c)}</td>" for c in row) + "</tr>" for row in table.rows)
    note = f"<p class='note'>{_esc(table.note)}</p>" if table.note else ""
    return f"<h3 id='{_esc(table.key)}'>{_esc(table.title)}</h3><table><tr>{head}</tr>{rows}</table>{note}"


def claims_html(claims: list[Claim]) -> str:
    css = {"holds": "holds", "does not hold": "fails"}
    claims, unchecked = split_claims(claims)
    note = ""
    if unchecked:
        heading, *items = unchecked_lines(unchecked)
        note = f"<p class='note'>{_esc(heading)}</p><ul>" + "".join(f"<li>{_esc(i)}</li>" for i in items) + "</ul>"
    rows = "".join(
        f"<tr><td>{_esc(c.claim)}</td><td class='{css.get(c.verdict, 'inconclusive')}'>{_esc(c.verdict)}"
        f"</td><td>{_esc(c.evidence)}</td></tr>"
        for c in claims
    )
    table = f"<table><tr><th>Claim</th><th>Verdict</th><th>Evidence</th></tr>{rows}</table>" if claims else ""
    return table + note


def bound_html(out_dir: Path, table: Table | None, notes, figures) -> str:
    """The share of the perfect-information bound beside the claims: its notes, table and rliable's
    figures, side by side where the page is wide enough; "" without a bound."""
    if table is None:
        return ""
    notes_html = "".join(f"<p class='note'>{_esc(n)}</p>" for n in notes)
    figures_html = "".join(  # the interval estimates (four panels side by side) get a row of their own
        f"<div class='beside{' wide' if f.key.endswith('interval_estimates') else ''}'>{figure_html(f, out_dir)}</div>"
        for f in figures
    )
    style = (
        "<style>.row{display:flex;flex-wrap:wrap;gap:1rem}.beside{flex:1 1 340px;min-width:300px}"
        ".wide{flex-basis:100%}</style>"
    )
    return f"{style}<div id='bound'>{notes_html}{table_html(table)}<div class='row'>{figures_html}</div></div>"


def _data_uri(png: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode()


def figure_html(figure: Figure, out_dir: Path) -> str:
    pdf = f" (<a href='{_esc(figure.pdf.relative_to(out_dir).as_posix())}'>PDF</a>)" if figure.pdf is not None else ""
    return (
        f"<figure id='{_esc(figure.key)}'><img alt='{_esc(figure.title)}' src='{_data_uri(figure.png)}'>"
        f"<figcaption><strong>{_esc(figure.title)}.</strong> {_esc(figure.caption)}{pdf}</figcaption></figure>"
    )


def page(title: str, body: str, script: str = "") -> str:
    # No external resource of any kind: the page must work from disk with no network.
    return (
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{_esc(title)}</title>"
        f"<meta name='viewport' content='width=device-width, initial-scale=1'><style>{CSS}</style></head>"
        f"<body>{body}{f'<script>{script}</script>' if script else ''}</body></html>"
    )


def run_slug(run: Run | FailedRun) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", run.name) + ".html"


def _svg_curve(x: np.ndarray, y: np.ndarray, width: int = 640, height: int = 200) -> str:
    """A small inline SVG line chart (no script, no library)."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2:
        return "<p class='note'>fewer than two logged iterations</p>"
    x0, x1, y0, y1 = x.min(), x.max(), y.min(), y.max()
    y1 = y1 if y1 > y0 else y0 + 1
    points = " ".join(
        f"{40 + (a - x0) / (x1 - x0) * (width - 50):.1f},{10 + (y1 - b) / (y1 - y0) * (height - 40):.1f}"
        for a, b in zip(x, y)
    )
    return (
        f"<svg width='{width}' height='{height}' role='img' aria-label='training reward'>"
        f"<polyline fill='none' stroke='#1f77b4' stroke-width='1.5' points='{points}'/>"
        f"<text x='0' y='15' font-size='10'>{y1:.1f}</text><text x='0' y='{height - 28}' font-size='10'>{y0:.1f}"
        f"</text><text x='40' y='{height - 8}' font-size='10'>{x0:.0f}</text><text x='{width - 5}' "
        f"y='{height - 8}' font-size='10' text-anchor='end'>{x1:.0f} episodes</text></svg>"
    )


def _episode_data(run: Run) -> dict:
    steps = run.steps(0)
    vmap = vertiport_map(run)
    env = run.config.get("env", {})
    return {
        "agents": int(steps["x_m"].shape[1]),
        "dt_s": float(env.get("dt_s", 30.0)),
        "half_width_m": vmap.area_half_width_m,
        "vertiports": [{"id": v.id, "name": v.name, "x_m": v.x_m, "y_m": v.y_m} for v in vmap.vertiports],
        "xy": np.stack([steps["x_m"], steps["y_m"]], -1).round(1).tolist(),
        "altitude": steps["altitude_m"].round(1).tolist(),
        "energy": steps["energy_kwh"].round(2).tolist(),
    }


def run_page(run: Run) -> str:
    m = run.metrics
    scalars = "".join(
        f"<tr><td>{_esc(k)}</td><td>{_esc(f'{v:.4g}' if isinstance(v, float) else v)}</td></tr>"
        for k, v in m.items()
        if not isinstance(v, (dict, list))
    )
    per_agent = m.get("per_agent", {})
    agents = len(next(iter(per_agent.values()), []))
    head = "".join(f"<th>{_esc(name)}</th>" for name in per_agent)
    agent_rows = "".join(
        f"<tr><td>{j + 1}</td>" + "".join(f"<td>{per_agent[name][j]:.3f}</td>" for name in per_agent) + "</tr>"
        for j in range(agents)
    )
    log = run.train_log
    curve = (
        _svg_curve(log["episodes"], log["episode_reward"])
        if "episode_reward" in log
        else "<p class='note'>This algorithm does not train: no learning curve.</p>"
    )
    try:
        data = json.dumps(_episode_data(run)).replace("</", "<\\/")
        viewer = (
            "<h2>Evaluation episode 0, step by step</h2><p><button id='play'>play</button> "
            "<input id='step' type='range' min='0' value='0' style='width:60%'> <span id='step-label'></span></p>"
            "<canvas id='map' width='640' height='640'></canvas><p class='note'>Filled dot: airborne; ring: on a "
            f"pad.</p><script id='episode-data' type='application/json'>{data}</script>"
        )
        script = VIEWER_JS
    except ReportError as error:
        viewer, script = f"<p class='note'>No episode viewer: {_esc(error)}</p>", ""
    gif = run.path / VIDEO_GIF
    video = (
        f"<h2>Evaluation episode 0 as a video</h2><img alt='evaluation episode 0' "
        f"src='data:image/gif;base64,{base64.b64encode(gif.read_bytes()).decode()}'><p class='note'>Pads with "
        "their queues; aircraft coloured by state of charge (triangle: airborne, dot: on a pad, grey cross: "
        "lost) with seats taken; red ring: separation lost in that step.</p>"
        if gif.is_file()
        else "<p class='note'>No video of an evaluation episode: the run has no eval_episode0.gif "
        "(eval.video=false, or a run from before videos).</p>"
    )
    config = (run.path / CONFIG).read_text() if (run.path / CONFIG).is_file() else f"(no {CONFIG})"
    body = (
        f"<nav><a href='../index.html'>← all runs</a></nav><h1>{_esc(paper.display_name(run.label))} · "
        f"{_esc(run.obs.upper())} · seed {run.seed}</h1><p class='note'>run directory: {_esc(run.name)}</p>"
        f"<h2>Training reward</h2>{curve}{video}{viewer}"
        f"<h2>Per agent (mean over evaluation episodes)</h2><table><tr><th>agent</th>{head}</tr>{agent_rows}</table>"
        f"<h2>Metrics</h2><table>{scalars}</table><h2>Configuration</h2><pre>{_esc(config)}</pre>"
    )
    return page(f"{run.label} {run.obs} seed {run.seed}", body, script)


def write_dashboard(
    out_dir: Path,
    *,
    source: str,
    runs: list[Run],
    failed: list[FailedRun],
    notes: list[str],
    claims: list[Claim],
    tables: list[Table],
    figures: list[Figure],
    run_pages: bool = True,
    bound_table: Table | None = None,
    bound_notes=(),
    bound_figures=(),
) -> Path:
    """index.html in ``out_dir``, and with ``run_pages`` a page per run in ``out_dir``/runs/; with
    ``bound_table`` (report/bound.py), the share of the perfect-information bound and its figures
    beside the claims."""
    runs_dir = out_dir / RUN_PAGES
    if run_pages:
        runs_dir.mkdir(parents=True, exist_ok=True)
    run_rows = []
    for run in sorted(runs, key=lambda r: (r.label, r.obs, r.seed)):
        name = _esc(run.name)
        if run_pages:
            (runs_dir / run_slug(run)).write_text(run_page(run))
            name = f"<a href='{RUN_PAGES}/{_esc(run_slug(run))}'>{name}</a>"
        run_rows.append(
            f"<tr><td>{name}</td>"
            f"<td>{_esc(paper.display_name(run.label))}</td><td>{_esc(run.obs.upper())}</td>"
            f"<td>{run.seed}</td><td>{run.metrics['services_per_episode']:.2f}</td>"
            f"<td>{run.metrics['reward_per_episode']:.1f}</td><td>finished</td></tr>"
        )
    for bad in failed:
        run_rows.append(
            f"<tr class='failed'><td>{_esc(bad.name)}</td><td colspan='5'>{_esc(bad.reason)}</td><td>failed</td></tr>"
        )
    failed_html = (
        "<p class='fails'>Failed or unfinished runs: " + ", ".join(_esc(f.name) for f in failed) + "</p>"
        if failed
        else ""
    )
    notes_html = "".join(f"<p class='note'>{_esc(n)}</p>" for n in notes)
    body = (
        "<h1>uam_torchrl — reproduction of Park et al. (IEEE T-IV 2023)</h1>"
        f"<p class='note'>Source: {_esc(source)} · {len(runs)} finished runs, {len(failed)} failed.</p>"
        f"{failed_html}{notes_html}"
        "<nav><a href='#claims'>claims</a><a href='#tables'>tables</a><a href='#figures'>figures</a>"
        "<a href='#runs'>runs</a></nav>"
        f"<h2 id='claims'>Headline claims</h2>{claims_html(claims)}"
        + bound_html(out_dir, bound_table, bound_notes, bound_figures)
        + "<h2 id='tables'>Tables</h2>"
        + "".join(table_html(t) for t in tables)
        + "<h2 id='figures'>Figures</h2>"
        + "".join(figure_html(f, out_dir) for f in figures)
        + "<h2 id='runs'>Runs</h2><table><tr><th>run</th><th>setting</th><th>obs</th><th>seed</th>"
        "<th>services / episode</th><th>reward / agent</th><th>status</th></tr>" + "".join(run_rows) + "</table>"
    )
    index = out_dir / INDEX_HTML
    index.write_text(page("uam_torchrl results", body))
    return index
