"""The interactive report of a saved solution: one self-contained HTML file (``report.html``) that
opens offline in any browser, and an index page (``index.html``) for a sweep directory.

The report holds the stick figure animated (play/pause, a time slider) and, linked to the same
cursor, the joint coordinates, torques (with their bounds), contact forces and the power of every
actuated joint, the phases marked on each; the costs, the physics report and the path-constraint
violations as tables; the problem file's text. The plots are Plotly's, its bundle inlined
(nothing is fetched); the stick figure's segments are computed here from the model's kinematics,
a list of frames in the page's JSON, and a few lines of JavaScript of ours move the figure and the
cursors (``Plotly.restyle``, ``Plotly.relayout``).

:func:`report_page` builds the page from a Solution in memory (what a notebook shows inline,
:func:`ocframe.results.solution.Solution._repr_html_`); :func:`write_report` from a results
directory; :func:`write_index` for a sweep directory; :func:`report` chooses.
"""
from __future__ import annotations

import csv
import html
import json
import math
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
from plotly.offline import get_plotlyjs

from ocframe.analysis.optima import describe
from ocframe.core.errors import OcframeError
from ocframe.model.physics import summary_lines
from ocframe.reports.common import COMPARE_COLORS, GROUP_COLORS, GROUP_LABELS, held_points, load_model_quietly
from ocframe.reports.scene import _group, stick_segments
from ocframe.results.solution import Solution, jsonable, register_report_view

#: At most this many frames of the stick figure: enough for a smooth slider, a small page.
MAX_FRAMES = 241
CURSOR_COLOR = "#e67e22"
PLOT_CONFIG = {"displaylogo": False, "responsive": True}


# ------------------------------------------------------------------------------------ data
def _model_of(sol, model):
    return model if model is not None else load_model_quietly(sol.extra.get("model_path"))


def _phases(sol) -> list[dict]:
    """[{name, start, end, transition}] of a multi-phase solution; [] for a single phase."""
    out = []
    for ph in sol.phases or []:
        info = ph.extra["phase"]
        out.append({"name": info["name"], "start": float(info["start"]), "end": float(info["start"]) + ph.duration,
                    "transition": info.get("transition", ""), "impulse": info.get("impulse") or {}})
    return out


def _contact_columns(sol, traj) -> list[tuple[str, str]]:
    """(column, label) of every contact force the trajectory has: each held point's F_x, F_y
    (``contact_forces`` of the solution or of its phases) and a fixed root's N_O1, N_A0, T_x."""
    out = []
    for part in [sol] + list(sol.phases or []):
        for f in part.extra.get("contact_forces", []) or []:
            for axis, col in zip("xy", f.get("columns", [])):
                if col is not None and col in traj and (col, f"F_{axis} at {f['point']}") not in out:
                    out.append((col, f"F_{axis} at {f['point']}"))
    out += [(c, label) for c, label in (("N_O1", "N_O1 (wrist)"), ("N_A0", "N_A0 (finger tip)"), ("T_x", "T_x"))
            if c in traj]
    return out


def _frames(model, sol, traj, t):
    """The stick figure's frames: {t, x, y} with x[k], y[k] the traces' coordinates at frame k
    (one trace per group of links, segments separated by null, then the joints, then the centre of
    mass), the traces' names and colours, and the drawing's extent."""
    q = np.asarray(traj["q"], float)
    idx = np.unique(np.array([int(np.argmin(np.abs(t - x))) for x in np.linspace(t[0], t[-1], MAX_FRAMES)]))
    segs = stick_segments(model, q[idx])
    groups = [g for g in GROUP_COLORS if any(_group(n) == g for n in segs)]
    com = np.asarray(model.point("com", q[idx]))
    xs, ys = [], []
    for k in range(len(idx)):
        fx, fy = [], []
        for g in groups:
            gx, gy = [], []
            for name, (p, d) in segs.items():
                if _group(name) == g:
                    gx += [p[k, 0], d[k, 0], None]
                    gy += [p[k, 1], d[k, 1], None]
            fx.append(gx)
            fy.append(gy)
        fx.append([p[k, 0] for p, _ in segs.values()])
        fy.append([p[k, 1] for p, _ in segs.values()])
        fx.append([com[k, 0]])
        fy.append([com[k, 1]])
        xs.append(fx)
        ys.append(fy)
    pts = np.concatenate([np.concatenate([p, d]) for p, d in segs.values()] + [com])
    return {"t": t[idx], "x": _rounded(xs), "y": _rounded(ys), "groups": groups,
            "lo": pts.min(0), "hi": pts.max(0), "com_path": np.asarray(model.point("com", q))}


def _rounded(nested, digits=4):
    if isinstance(nested, list):
        return [_rounded(v, digits) for v in nested]
    return None if nested is None else round(float(nested), digits)


# ----------------------------------------------------------------------------------- plots
def _time_layout(title, ytitle, t, phases):
    """A time plot's layout: shape 0 is the cursor (the script moves it), then each phase's start
    (dash-dot, named) and every other phase shaded."""
    shapes = [dict(type="line", xref="x", yref="paper", x0=float(t[0]), x1=float(t[0]), y0=0, y1=1,
                   line=dict(color=CURSOR_COLOR, width=2))]
    notes = []
    for k, ph in enumerate(phases):
        if k:
            shapes.append(dict(type="line", xref="x", yref="paper", x0=ph["start"], x1=ph["start"], y0=0, y1=1,
                               line=dict(color="#555555", width=1, dash="dashdot")))
        if k % 2:
            shapes.append(dict(type="rect", xref="x", yref="paper", x0=ph["start"], x1=ph["end"], y0=0, y1=1,
                               fillcolor="#888888", opacity=0.08, line=dict(width=0), layer="below"))
        notes.append(dict(x=ph["start"], y=1, xref="x", yref="paper", text=f" {html.escape(ph['name'])}",
                          showarrow=False, xanchor="left", yanchor="top", font=dict(size=10, color="#555555")))
    return go.Layout(title=dict(text=title, font=dict(size=14)), xaxis=dict(title="t (s)", range=[t[0], t[-1]]),
                     yaxis=dict(title=ytitle), shapes=shapes, annotations=notes, height=340,
                     margin=dict(l=60, r=20, t=40, b=45), legend=dict(font=dict(size=10)), template="plotly_white")


#: One colour per joint, the PNG figures' first: a torque and its bound lines share theirs.
PALETTE = COMPARE_COLORS + ["#17becf", "#bcbd22", "#e377c2", "#7f7f7f", "#8c564b", "#1b9e77"]


def _color(j):
    return PALETTE[j % len(PALETTE)]


def _time_plots(sol, traj, t, phases, model) -> list[tuple[str, go.Figure]]:
    """(div id, figure) of every plot against time, each with the cursor as its first shape."""
    q, qd, tau = (np.asarray(traj[k], float) for k in ("q", "qd", "tau"))
    names = list(sol.joint_names)
    angular = list(model.angular) if model is not None else [n not in ("root_x", "root_y") for n in names]
    plots = []
    ang = [j for j, a in enumerate(angular) if a]
    if ang:
        fig = go.Figure(layout=_time_layout("Joint angles", "angle (deg)", t, phases))
        for j in ang:
            fig.add_scatter(x=t, y=np.degrees(q[:, j]), name=names[j], mode="lines", line=dict(color=_color(j)))
        plots.append(("ocf-angles", fig))
    lin = [j for j, a in enumerate(angular) if not a]
    if lin:
        fig = go.Figure(layout=_time_layout("Root position", "position (m)", t, phases))
        for j in lin:
            fig.add_scatter(x=t, y=q[:, j], name=names[j], mode="lines")
        plots.append(("ocf-root", fig))
    act = list(sol.actuated_names)
    if act:
        limits = sol.extra.get("torque_limits") or {}
        fig = go.Figure(layout=_time_layout("Joint torques" + ("" if limits else " (no bounds saved)"),
                                            "torque (N m)", t, phases))
        for j, name in enumerate(act):
            color = _color(j)
            fig.add_scatter(x=t, y=tau[:, j], name=name, legendgroup=name, mode="lines", line=dict(color=color))
            for b in limits.get(name) or []:
                if b is not None and math.isfinite(b):
                    fig.add_scatter(x=[t[0], t[-1]], y=[b, b], name=f"{name} bound", legendgroup=name,
                                    showlegend=False, mode="lines", hoverinfo="name+y",
                                    line=dict(color=color, dash="dash", width=1))
        plots.append(("ocf-torques", fig))
        power = qd[:, [names.index(n) for n in act]] * tau
        fig = go.Figure(layout=_time_layout("Joint power (q'·τ)", "power (W)", t, phases))
        for j, name in enumerate(act):
            fig.add_scatter(x=t, y=power[:, j], name=name, mode="lines", line=dict(color=_color(j)))
        plots.append(("ocf-power", fig))
    forces = _contact_columns(sol, traj)
    if forces:
        fig = go.Figure(layout=_time_layout("Contact forces", "force on the body (N)", t, phases))
        for k, (col, label) in enumerate(forces):
            fig.add_scatter(x=t, y=np.asarray(traj[col], float), name=label, mode="lines",
                            line=dict(color=_color(k), dash="dash" if label.startswith("F_x") else None))
        plots.append(("ocf-forces", fig))
    return plots


def _stick_plot(frames, sol, model, traj) -> go.Figure:
    """The stick figure at frame 0: traces 0.. are the moving ones (groups, joints, centre of mass),
    then the static ones (the centre of mass's path, the floor, the held points)."""
    grounds = [f["ground"] for f in sol.extra.get("contact_forces", []) or [] if "ground" in f]
    floor = float(min(grounds)) if grounds else 0.0
    fig = go.Figure()
    for g, x, y in zip(frames["groups"], frames["x"][0], frames["y"][0]):
        label = "body" if frames["groups"] == ["body"] else GROUP_LABELS[g]
        fig.add_scatter(x=x, y=y, mode="lines", name=label, line=dict(color=GROUP_COLORS[g], width=4))
    fig.add_scatter(x=frames["x"][0][-2], y=frames["y"][0][-2], mode="markers", name="joints",
                    marker=dict(color="#444444", size=6), showlegend=False)
    fig.add_scatter(x=frames["x"][0][-1], y=frames["y"][0][-1], mode="markers", name="centre of mass",
                    marker=dict(color="#2e8b57", size=10, symbol="circle-open", line=dict(width=2)))
    com = frames["com_path"]
    fig.add_scatter(x=com[:, 0], y=com[:, 1], mode="lines", name="its path", hoverinfo="skip",
                    line=dict(color="#2e8b57", dash="dot", width=1))
    lo, hi = frames["lo"].copy(), frames["hi"].copy()
    pad = 0.08 * max(hi - lo)
    if lo[1] >= floor - 1e-3:  # the floor is in view, unless the body goes below it (under a bar)
        lo[1] = floor
        fig.add_scatter(x=[lo[0] - pad, hi[0] + pad], y=[floor, floor], mode="lines", name="floor",
                        hoverinfo="skip", line=dict(color="#444444", width=2))
    held = held_points(sol, model, traj)
    if held:
        fig.add_scatter(x=[p[0] for p in held], y=[p[1] for p in held], mode="markers", name="held points",
                        marker=dict(color="white", size=10, line=dict(color="#444444", width=2)))
    fig.update_layout(title=dict(text="Stick figure", font=dict(size=14)), height=460, template="plotly_white",
                      xaxis=dict(title="x (m)", range=[lo[0] - pad, hi[0] + pad], constrain="domain"),
                      yaxis=dict(title="y (m)", range=[lo[1] - pad, hi[1] + pad], scaleanchor="x", scaleratio=1),
                      margin=dict(l=55, r=20, t=40, b=45), legend=dict(font=dict(size=10)))
    return fig


def _div(div_id, fig) -> str:
    return fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id, config=PLOT_CONFIG)


# ---------------------------------------------------------------------------------- tables
def _table(header, rows, cls="") -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header or [])
    body = "".join("<tr>" + "".join(f"<td>{_cell(v)}</td>" for v in r) + "</tr>" for r in rows)
    return (f"<table class='{cls}'>" + (f"<thead><tr>{head}</tr></thead>" if header else "")
            + f"<tbody>{body}</tbody></table>")


def _cell(v) -> str:
    if isinstance(v, bool) or v is None:
        return html.escape(str(v if v is not None else ""))
    if isinstance(v, (int, float)):
        return f"{v:.6g}" if isinstance(v, float) else str(v)
    return html.escape(str(v))


def _parts(sol):
    """(label, solution) of the whole movement and, over several phases, of each phase."""
    return [("all phases" if sol.phases else "", sol)] + [(f"phase {p.extra['phase']['name']}", p)
                                                           for p in sol.phases or []]


def _costs_table(sol) -> str:
    rows = []
    for label, part in _parts(sol):
        rows += [(label, k, v) for k, v in part.costs.items() if isinstance(v, (int, float))]
        if part.extra.get("duration_bounds"):
            lo, hi = part.extra["duration_bounds"]
            rows.append((label, "duration (free)", f"{part.duration:.6g} s in [{lo:g}, {hi:g}]"))
    if not sol.phases:  # one part: no column to tell the parts apart
        return _table(["cost", "value"], [r[1:] for r in rows], "costs")
    return _table(["part", "cost", "value"], rows, "costs")


def _physics_tables(sol) -> str:
    """The physics report of each part: the equations-of-motion residual per coordinate, the flight
    phases' drift, the contacts and the ringing of the held forces, each as a table."""
    out = []
    for label, part in _parts(sol):
        rep = part.extra.get("physics")
        if not isinstance(rep, dict):
            continue
        r = rep["eom_residual"]
        title = f"<h3>{html.escape(label or 'physics')}</h3>"
        lines = "".join(f"<li>{html.escape(s)}</li>" for s in summary_lines(rep))
        eom = _table(["coordinate", f"largest residual ({r['unit']})"],
                     [(k, v) for k, v in (r.get("per_coordinate") or {}).items()], "physics eom")
        flight = _table(["flight from (s)", "to (s)", "angular momentum", "drift", "relative drift",
                         "CoM off the ballistic path (m)", "relative"],
                        [(f["t0"], f["t1"], f["angular_momentum"]["mean"], f["angular_momentum"]["drift"],
                          f["angular_momentum"]["relative_drift"], f["com"]["max_deviation"],
                          f["com"]["relative_deviation"]) for f in rep.get("flight", [])], "physics flight")
        contacts = _table(["contact", "unilateral", "smallest normal (N)", "at (s)", "friction",
                           "smallest friction margin (N)", "ok"],
                          [("+".join(c["points"]), c["unilateral"], c["min_normal"]["value"], c["min_normal"]["t"],
                            c.get("friction"), (c.get("friction_margin") or {}).get("min"), c["ok"])
                           for c in rep.get("contacts", [])], "physics contacts")
        ringing = _table(["force", "largest ringing (N)", "of the body weight", "at (s)"],
                         [(g["force"], g["max"], f"{g['body_weights']:.2%}", g["t"]) for g in rep.get("ringing", [])],
                         "physics ringing")
        out.append(f"{title}<ul>{lines}</ul><div class='tables'>{eom}"
                   + (flight if rep.get("flight") else "") + (contacts if rep.get("contacts") else "")
                   + (ringing if rep.get("ringing") else "") + "</div>")
    return "".join(out) or "<p>No physics report in this solution.</p>"


def _violations_table(sol) -> str:
    # A multi-phase solution's own violations are its phases', named "phase.constraint".
    rows = [(name, v.get("worst", ""), v.get("value"), v.get("bound"), v.get("unit", ""), v.get("t"),
             v.get("absolute"), v.get("relative"), "between points" if v.get("between_points") else "")
            for part in ([sol] if sol.violations else sol.phases or []) for name, v in (part.violations or {}).items()]
    if not rows:
        return "<p>No path constraints.</p>"
    return _table(["constraint", "worst", "value", "bound", "unit", "t (s)", "absolute", "relative", ""],
                  rows, "violations")


def _phases_table(phases) -> str:
    if not phases:
        return ""
    return _table(["phase", "start (s)", "end (s)", "duration (s)", "transition", "impulse (N s)"],
                  [(p["name"], p["start"], p["end"], p["end"] - p["start"], p["transition"],
                    ", ".join(f"{k} {v:.4g}" for k, v in p["impulse"].items())) for p in phases], "phases")


def _summary_table(sol) -> str:
    rows = [("problem", sol.problem), ("status", f"{'optimal' if sol.success else 'NOT AN OPTIMUM'}: {sol.status_msg}"),
            ("iterations", f"{sol.iterations} ({sol.wall_time_s:.2f} s in Ipopt)"),
            ("duration", f"{sol.duration:.4g} s"),
            ("parameters", ", ".join(f"{k} = {v}" for k, v in (sol.parameters or {}).items()))]
    rows += [("WARNING", w) for w in sol.extra.get("warnings", []) or []]  # the phases' included
    return _table(None, rows, "summary")


# ------------------------------------------------------------------------------------ page
STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:1.2em auto;max-width:1200px;color:#222;
padding:0 1em}
h1{font-size:1.4em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ddd}h3{font-size:1em}
table{border-collapse:collapse;margin:.4em 1em .8em 0;font-size:.85em;display:inline-table;vertical-align:top}
th,td{border:1px solid #ddd;padding:2px 8px;text-align:left}th{background:#f4f4f4}
pre{background:#f8f8f8;border:1px solid #ddd;padding:.6em;overflow:auto;font-size:.8em}
#ocf-controls{position:sticky;top:0;background:#fff;z-index:10;padding:.4em 0;border-bottom:1px solid #eee;
display:flex;gap:.8em;align-items:center}
#ocf-slider{flex:1}#ocf-time{font-variant-numeric:tabular-nums;min-width:9em}
.grid{display:grid;grid-template-columns:repeat(2,minmax(0,1fr));gap:.4em}
@media (max-width:900px){.grid{grid-template-columns:minmax(0,1fr)}}
.failed{color:#b00;font-weight:bold}
"""

# The slider, the play button and what they move: the stick figure's traces (restyle) and the
# cursor, shape 0 of every time plot (relayout). Plays in real time, the movement's duration over.
SCRIPT = """
(function () {
  const R = JSON.parse(document.getElementById('ocf-data').textContent);
  const slider = document.getElementById('ocf-slider'), label = document.getElementById('ocf-time');
  const button = document.getElementById('ocf-play');
  const stick = document.getElementById('ocf-stick');
  let frame = 0, timer = null, t0 = 0;
  function show(k) {
    frame = k;
    slider.value = k;
    const t = R.t[k];
    label.textContent = 't = ' + t.toFixed(3) + ' s' + (R.phases.length ? '  (' + phaseAt(t) + ')' : '');
    if (stick) Plotly.restyle(stick, {x: R.x[k], y: R.y[k]}, R.moving);
    for (const id of R.timePlots) {
      const div = document.getElementById(id);
      if (div) Plotly.relayout(div, {'shapes[0].x0': t, 'shapes[0].x1': t});
    }
  }
  function phaseAt(t) {
    let name = R.phases[0].name;
    for (const p of R.phases) if (t >= p.start) name = p.name;
    return name;
  }
  function tick(now) {
    if (timer === null) return;
    const t = R.t[0] + (now - t0) / 1000 * R.speed;
    let k = frame;
    while (k < R.t.length - 1 && R.t[k + 1] <= t) k++;
    if (k !== frame) show(k);
    if (k >= R.t.length - 1) { stop(); return; }
    timer = requestAnimationFrame(tick);
  }
  function stop() { if (timer !== null) cancelAnimationFrame(timer); timer = null; button.textContent = 'play'; }
  function play() {
    if (frame >= R.t.length - 1) show(0);
    t0 = performance.now() - (R.t[frame] - R.t[0]) / R.speed * 1000;
    button.textContent = 'pause';
    timer = requestAnimationFrame(tick);
  }
  slider.addEventListener('input', function () { stop(); show(parseInt(slider.value, 10)); });
  button.addEventListener('click', function () { timer === null ? play() : stop(); });
  window.ocfShow = show;
  show(0);
})();
"""


def report_page(sol: Solution, *, model=None, problem_text=None, problem_name="problem file") -> str:
    """The report of ``sol`` as one self-contained HTML document (plotly.js inlined). ``model``: the
    loaded model (default: solution.json's ``model_path``; without one there is no stick figure);
    ``problem_text``: the problem file's text, shown at the end."""
    model = _model_of(sol, model)
    traj = sol.trajectory()
    t = np.asarray(traj["t"], float)
    phases = _phases(sol)
    plots = _time_plots(sol, traj, t, phases, model)
    frames = None
    if model is not None:
        try:
            frames = _frames(model, sol, traj, t)
        except OcframeError:  # a model edited since the solve: the plots still come
            frames = None
    if frames is None:
        idx = np.unique(np.linspace(0, len(t) - 1, min(len(t), MAX_FRAMES)).astype(int))
        frames = {"t": t[idx], "x": [], "y": [], "groups": []}
    n_moving = len(frames["groups"]) + 2
    data = {"t": _rounded(list(frames["t"]), 6), "x": frames["x"], "y": frames["y"],
            "moving": list(range(n_moving)), "timePlots": [i for i, _ in plots],
            "phases": [{"name": p["name"], "start": p["start"]} for p in phases],
            "speed": 1.0 if t[-1] - t[0] <= 3.0 else (t[-1] - t[0]) / 3.0}
    stick = (_div("ocf-stick", _stick_plot(frames, sol, model, traj)) if frames["x"]
             else "<p>No stick figure: solution.json names no model file that loads (model_path).</p>")
    status = "" if sol.success else f"<p class='failed'>NOT AN OPTIMUM: {html.escape(sol.status_msg)}</p>"
    problem = (f"<h2>Problem file</h2><p>{html.escape(problem_name)}</p><pre>{html.escape(problem_text)}</pre>"
               if problem_text else "")
    # "</" inside the JSON would end the script element early; "<\\/" is the same string to JSON.
    payload = json.dumps(jsonable(data), separators=(",", ":")).replace("</", "<\\/")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>{html.escape(sol.problem)}: ocframe report</title>
<style>{STYLE}</style>
<script type="text/javascript">{get_plotlyjs()}</script>
</head><body>
<h1>{html.escape(sol.problem)}</h1>
{status}
{_summary_table(sol)}
{_phases_table(phases)}
<div id="ocf-controls"><button id="ocf-play" type="button">play</button>
<input id="ocf-slider" type="range" min="0" max="{len(frames['t']) - 1}" value="0" step="1" aria-label="time">
<span id="ocf-time">t = {frames['t'][0]:.3f} s</span></div>
<div class="grid">{stick}{''.join(_div(i, f) for i, f in plots)}</div>
<h2>Costs</h2>{_costs_table(sol)}
<h2>Path constraints: largest violation on the saved grid</h2>{_violations_table(sol)}
<h2>Physics report</h2>{_physics_tables(sol)}
{problem}
<script type="application/json" id="ocf-data">{payload}</script>
<script type="text/javascript">{SCRIPT}</script>
</body></html>
"""


def _problem_file(directory: Path, problem_file=None):
    """The problem file to show: the one given, else the one TOML file of the directory that is not
    the model (a copy the solve left there), else none."""
    if problem_file is not None:
        return Path(problem_file)
    found = sorted(p for p in directory.glob("*.toml"))
    return found[0] if len(found) == 1 else None


def _check_results_dir(directory: Path):
    if not directory.is_dir():
        raise OcframeError(f"{directory}: no such directory; give a directory written by ocframe solve "
                           "(with solution.json and trajectory.csv) or by ocframe sweep (with table.csv)")
    for name in ("solution.json", "trajectory.csv"):
        if not (directory / name).is_file():
            raise OcframeError(f"{directory}: not a results directory ({name} missing); give a directory "
                               "written by ocframe solve or ocframe sweep, or solve first: ocframe solve FILE --out "
                               f"{directory}")


def write_report(directory, problem_file=None, out=None) -> Path:
    """``report.html`` in the results directory ``directory`` (written by ``ocframe solve``), or at
    ``out``; ``problem_file``: the problem file to show (default: a ``.toml`` file in the directory)."""
    directory = Path(directory)
    _check_results_dir(directory)
    sol = Solution.load(directory)
    problem = _problem_file(directory, problem_file)
    text = problem.read_text() if problem is not None and problem.is_file() else None
    path = Path(out) if out is not None else directory / "report.html"
    path.write_text(report_page(sol, problem_text=text, problem_name=str(problem)), encoding="utf-8")
    return path


# ----------------------------------------------------------------------------------- sweep
def _sweep_points(sweep_dir: Path) -> list[tuple[Path, dict]]:
    return [(p, json.loads((p / "solution.json").read_text())) for p in sorted(sweep_dir.iterdir())
            if (p / "solution.json").is_file()]


def _optima_plot(points) -> go.Figure:
    """Every start of every point, coloured by the local optimum it reached (optimum 1 the best of
    its point), crosses where a start did not converge: the sweep's map of local optima. Its J is
    drawn relative to its point's best, J / J_best - 1, so that the optima of one point stand apart
    however far the points' J are (J itself on hover)."""
    marks = {}  # legend entry -> (x, y, hover): one trace each, optimum 1 first
    for p, d in points:
        info = d.get("sweep", {})
        group_of = {k: i for i, g in enumerate(info.get("optima") or []) for k in g["starts"]}
        Js = [s["J"] for s in info.get("starts", []) if isinstance(s.get("J"), (int, float))]
        best = (info.get("optima") or [{"J": min(Js, default=math.nan)}])[0]["J"]
        for s in info.get("starts", []):
            J, i = s.get("J"), group_of.get(s.get("start"))
            if isinstance(J, (int, float)):
                m = marks.setdefault(-1 if i is None else i, ([], [], []))
                m[0].append(p.name)
                m[1].append(J / best - 1.0 if best else J)
                m[2].append(f"start {s.get('start')}" + (f" ({s['kind']})" if s.get("kind") else "") + f": J = {J:.6g}")
    fig = go.Figure()
    for i in sorted(marks, key=lambda i: (i < 0, i)):
        x, y, text = marks[i]
        fig.add_scatter(x=x, y=y, text=text, mode="markers", name=f"optimum {i + 1}" if i >= 0 else "not converged",
                        marker=dict(size=11, symbol="circle" if i >= 0 else "x",
                                    color=_color(i) if i >= 0 else "#555555"))
    fig.update_layout(title=dict(text="Local optima: every start's J, relative to its point's best optimum (1)",
                                 font=dict(size=14)),
                      xaxis=dict(title="point", type="category"), yaxis=dict(title="J / J_best - 1"), height=420,
                      template="plotly_white", margin=dict(l=60, r=20, t=40, b=80))
    return fig


def write_index(sweep_dir, reports=True) -> Path:
    """``index.html`` in a sweep directory: the sweep's table (table.csv) with a link to every
    point's report, and the map of local optima; with ``reports``, each point's report.html too."""
    sweep_dir = Path(sweep_dir)
    points = _sweep_points(sweep_dir)
    if reports:
        for p, _ in points:
            write_report(p)
    with open(sweep_dir / "table.csv", newline="") as f:
        table = list(csv.reader(f))
    header, rows = (table[0], table[1:]) if table else ([], [])
    links = "".join(f"<li><a href='{html.escape(p.name)}/report.html'>{html.escape(p.name)}</a>: "
                    f"{'optimal' if d.get('success') else 'NOT AN OPTIMUM'}, J = {_cell(d.get('J'))}"
                    + (f"; local optima of its starts: "
                       f"{html.escape(describe(d['sweep']['optima'], len(d['sweep'].get('starts', []))))}"
                       if d.get("sweep", {}).get("optima") is not None else "") + "</li>"
                    for p, d in points)
    name = sweep_dir.name
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(name)}: ocframe sweep</title>
<style>{STYLE}</style><script type="text/javascript">{get_plotlyjs()}</script></head><body>
<h1>Sweep {html.escape(name)}</h1>
<h2>Points</h2><ul>{links}</ul>
<h2>Map of local optima</h2>{_div("ocf-optima", _optima_plot(points))}
<h2>Table</h2><div style='overflow-x:auto'>{_table(header, rows, "sweep")}</div>
</body></html>
"""
    path = sweep_dir / "index.html"
    path.write_text(page, encoding="utf-8")
    return path


def report(directory, problem_file=None) -> Path:
    """The report of a results directory, or the index page (and the points' reports) of a sweep
    directory (one with table.csv and no solution.json)."""
    directory = Path(directory)
    if directory.is_dir() and not (directory / "solution.json").exists() and (directory / "table.csv").exists():
        return write_index(directory)
    return write_report(directory, problem_file)


register_report_view(report_page)  # a Solution in a notebook shows its report once this module is imported
