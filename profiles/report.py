"""Progress reports for the therapist (reference 7.5.2, Figures 7.10-7.12), as HTML or PDF.

Per session and per week: walking velocity, reaching height left and right, cervical range of motion,
each with the patient's baseline and goal and a mark where the progression first passes 15 % over the
first session (clinically relevant); then smoothness and relaxation; then a table of sessions.

    python -m profiles report P-0042 --out report.html      # or report.pdf
"""
from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import matplotlib

matplotlib.use("Agg")   # files only: no display is needed or wanted
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402

from profiles.history import SessionRow, session_rows  # noqa: E402
from profiles.parameters import PARAMETERS  # noqa: E402
from profiles.profile import Profile  # noqa: E402

CLINICAL_PROGRESS = 0.15      # 15 % over the first session is clinically relevant (reference 7.5.2)


@dataclass(frozen=True)
class Line:
    label: str
    game: str
    measure: str
    parameter: str | None     # the profile parameter whose baseline and goal are drawn


PANELS = [
    ("Walking velocity", "km/h", [Line("walking", "temple_of_magupta", "mean_speed_kmh", "walking_speed_kmh")]),
    ("Reaching height", "m", [Line("left", "face_of_cronos", "best_left_m", "reach_height_left_m"),
                              Line("right", "face_of_cronos", "best_right_m", "reach_height_right_m")]),
    ("Cervical range of motion", "deg", [
        Line("flexion-extension", "three_wind_gods", "best_flexion_deg", "cervical_flexion_deg"),
        Line("rotation", "three_wind_gods", "best_rotation_deg", "cervical_rotation_deg"),
        Line("lateral flexion", "three_wind_gods", "best_lateral_deg", "cervical_lateral_deg")]),
    ("Smoothness and relaxation", "", [
        Line("smooth head movements (count)", "three_wind_gods", "smooth_movements", None),
        Line("relaxation after a reach (s)", "face_of_cronos", "mean_relax_s", None)]),
]
COLOURS = ["#1f5fbf", "#d9480f", "#2b8a3e", "#7048e8"]


def series(rows: list[SessionRow], line: Line) -> list[tuple[int, float]]:
    """(session number, value) for every session where the game measured it."""
    out = []
    for number, row in enumerate(rows, start=1):
        value = row.games.get(line.game, {}).get(line.measure)
        if isinstance(value, (int, float)):
            out.append((number, float(value)))
    return out


def first_clinical_progress(points: list[tuple[int, float]]) -> int | None:
    """The first session whose value is 15 % above the first one's (None if it never is)."""
    if not points or points[0][1] <= 0:
        return None
    first = points[0][1]
    return next((n for n, v in points[1:] if v >= first * (1 + CLINICAL_PROGRESS)), None)


def weekly(rows: list[SessionRow], points: list[tuple[int, float]]) -> list[tuple[float, float, str]]:
    """Mean per ISO week, placed at the mean session number of that week."""
    groups: dict[str, list[tuple[int, float]]] = {}
    for n, v in points:
        groups.setdefault(rows[n - 1].week, []).append((n, v))
    return [(sum(n for n, _ in g) / len(g), sum(v for _, v in g) / len(g), week) for week, g in groups.items()]


def figure(rows: list[SessionRow], profile: Profile, title: str, unit: str, lines: list[Line]):
    fig, ax = plt.subplots(figsize=(9, 3.6), dpi=110)
    drawn = False
    for colour, line in zip(COLOURS[:len(lines)], lines, strict=True):
        points = series(rows, line)
        if not points:
            continue
        drawn = True
        xs, ys = zip(*points, strict=True)
        ax.plot(xs, ys, "o-", color=colour, label=f"{line.label} (session)", linewidth=2)
        week = weekly(rows, points)
        if len(week) > 1:
            ax.plot([w[0] for w in week], [w[1] for w in week], "s--", color=colour, alpha=0.55,
                    label=f"{line.label} (week mean)")
        if line.parameter:
            ax.axhline(profile.baseline(line.parameter), color=colour, linestyle=":", linewidth=1.2)
            ax.axhline(profile.goal(line.parameter), color=colour, linestyle="-.", linewidth=1.2)
        mark = first_clinical_progress(points)
        if mark is not None:
            ax.axvline(mark, color=colour, linestyle="--", alpha=0.6)
            ax.annotate("+15 %", (mark, max(ys)), textcoords="offset points", xytext=(4, -12), color=colour,
                        fontsize=10, fontweight="bold")
    ax.set_title(title + (f" ({unit})" if unit else ""), fontsize=13, loc="left")
    ax.set_xlabel("session")
    ax.grid(alpha=0.3)
    if rows:
        ax.set_xlim(0.5, len(rows) + 0.5)
        ax.set_xticks(range(1, len(rows) + 1))
    if drawn:
        ax.legend(fontsize=8, loc="best", ncol=2, framealpha=0.8)
        ax.text(1.0, -0.28, "dotted: baseline   dash-dot: goal   dashed: first +15 % over session 1",
                transform=ax.transAxes, ha="right", fontsize=8, color="#555")
    else:
        ax.text(0.5, 0.5, "not measured yet", transform=ax.transAxes, ha="center", va="center", color="#777")
    fig.tight_layout()
    return fig


def _table_rows(rows: list[SessionRow]) -> list[list[str]]:
    table = []
    for number, row in enumerate(rows, start=1):
        date = row.started.strftime("%Y-%m-%d %H:%M") if row.started else "?"
        games = ", ".join(f"{g} x{n}" for g, n in sorted(row.plays.items())) or "-"
        walking = row.games.get("temple_of_magupta", {}).get("mean_speed_kmh", "")
        reach = row.games.get("face_of_cronos", {})
        rotation = row.games.get("three_wind_gods", {}).get("best_rotation_deg", "")
        table.append([str(number), date, row.week, "yes" if row.closed else "cut off", games, str(walking),
                      f"{reach.get('best_left_m', '')} / {reach.get('best_right_m', '')}", str(rotation)])
    return table


TABLE_HEAD = ["#", "date", "week", "closed", "games played", "walking km/h", "reach L / R m", "rotation deg"]


def build_report(profile: Profile, sessions_dir: Path, out: Path) -> Path:
    """Write the report to ``out`` (.html or .pdf) and return its path."""
    rows = session_rows(sessions_dir)
    figures = [figure(rows, profile, title, unit, lines) for title, unit, lines in PANELS]
    out = Path(out)
    try:
        if out.suffix.lower() == ".pdf":
            with PdfPages(out) as pdf:
                for fig in figures:
                    pdf.savefig(fig)
                pdf.savefig(_table_figure(profile, rows))
        else:
            out.write_text(_html(profile, rows, figures), encoding="utf-8")
    finally:
        plt.close("all")
    return out


def _table_figure(profile: Profile, rows: list[SessionRow]):
    fig, ax = plt.subplots(figsize=(11, 0.6 + 0.35 * max(1, len(rows))), dpi=110)
    ax.axis("off")
    table = ax.table(cellText=_table_rows(rows) or [["-"] * len(TABLE_HEAD)], colLabels=TABLE_HEAD, loc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    ax.set_title(f"Sessions of {profile.alias} ({profile.patient})", loc="left")
    return fig


def _html(profile: Profile, rows: list[SessionRow], figures) -> str:
    images = []
    for fig in figures:
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png")
        images.append(base64.b64encode(buffer.getvalue()).decode("ascii"))
    baselines = "".join(
        f"<tr><td>{html.escape(p.label)}</td><td>{profile.baseline(name):g} {p.unit}</td>"
        f"<td>{profile.goal(name):g} {p.unit}</td></tr>" for name, p in PARAMETERS.items())
    table = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in _table_rows(rows))
    head = "".join(f"<th>{h}</th>" for h in TABLE_HEAD)
    generated = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    changes = "".join(f"<li>{html.escape(str(h.get('when', '')))}: {html.escape(str(h.get('what')))} "
                      f"{html.escape(str(h.get('old')))} &rarr; {html.escape(str(h.get('new')))} "
                      f"({html.escape(str(h.get('why', '')))})</li>"
                      for h in profile.history if str(h.get("what", "")).startswith(("baseline.", "goal.")))
    charts = "".join(f'<img alt="{html.escape(t)}" src="data:image/png;base64,{i}">'
                     for (t, _, _), i in zip(PANELS, images, strict=True))
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Magupta progress: {html.escape(profile.alias)}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#111}}
table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #bbb;padding:4px 8px;font-size:14px}}
th{{background:#eee}}img{{max-width:100%}}</style></head><body>
<h1>Progress of {html.escape(profile.alias)} <small>({html.escape(profile.patient)})</small></h1>
<p>{len(rows)} sessions; report made {generated}. A progression of 15 % over the first session counts as
clinically relevant and is marked on each chart.</p>
{charts}
<h2>Baselines and goals</h2><table><tr><th>parameter</th><th>baseline</th><th>goal</th></tr>{baselines}</table>
<h2>Sessions</h2><table><tr>{head}</tr>{table}</table>
<h2>Changes of baselines and goals</h2><ul>{changes or '<li>none yet</li>'}</ul>
</body></html>
"""
