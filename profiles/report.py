"""Progress reports for the therapist (reference 7.5.2, Figures 7.10-7.12), as a PDF to file or as HTML.

The first page names the patient (pseudonym and alias), the period from the first to the last session,
the number of sessions, and per parameter the change against the baseline and the goal; then the
clinical outcomes with their change pre -> post. Charts follow, two to an A4 page: per session and per
week the study's measures (walking speed, reach height per arm, the neck's arcs), with the baseline, the
goal and a mark where the progression first passes 15 % over the first session (clinically relevant);
then the sessions and the changes of baselines and goals, in tables that wrap to the page.

    python -m profiles report P-0042 --out report.pdf        # or report.html: the same content

The page layout (``Heading``, ``Text``, ``Table``, ``Chart`` blocks, rendered by :func:`render_pdf` and
:func:`render_html`) is shared with the group analysis (``profiles.study``).

The per-week means and the +15 % mark are the study module's (``mocap.parameters.study``), as everywhere::

>>> first_clinical_progress([(1, 3.0), (2, 3.3), (3, 3.46)])
3
>>> fmt(134.58, "deg"), fmt(2.0309, "m"), fmt(0.25, "km/h", sign=True)
('134.6°', '2.03 m', '+0.25 km/h')
"""
from __future__ import annotations

import base64
import html
import io
import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from functools import lru_cache
from pathlib import Path

import matplotlib

matplotlib.use("Agg")   # files only: no display is needed or wanted
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402
from matplotlib.font_manager import FontProperties, findfont  # noqa: E402
from matplotlib.ft2font import FT2Font, LoadFlags  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from mocap.parameters.study import CLINICAL_PROGRESS, first_clinical_progress, weekly_means  # noqa: E402
from profiles.history import MEASURES, Measure, SessionRow, session_rows, session_value  # noqa: E402
from profiles.outcomes import INSTRUMENTS, pre_post  # noqa: E402
from profiles.parameters import PARAMETERS  # noqa: E402
from profiles.profile import Profile  # noqa: E402


# --- a document: blocks that render to A4 pages and to HTML ----------------------------------------
@dataclass
class Heading:
    text: str
    level: int = 1


@dataclass
class Text:
    text: str
    size: float = 10.0
    colour: str = "#111111"


@dataclass
class Table:
    head: list[str]
    rows: list[list[str]]
    widths: list[float]            # column widths as parts of the text width (they are normalised)
    size: float = 9.0


@dataclass
class Chart:
    title: str
    draw: Callable[[Axes], None]   # draws into the axes; puts its legend below them (see legend_below)


@dataclass
class PageBreak:
    pass


Block = Heading | Text | Table | Chart | PageBreak


@dataclass
class Document:
    title: str                     # the browser's title and the header line of every PDF page
    blocks: list[Block] = field(default_factory=list)


A4_IN = (8.27, 11.69)
MARGIN_IN = (0.65, 0.75, 0.6)      # sides, top, bottom
CHART_IN = 4.9                     # a chart with its title and legend: two fit on an A4 page
LINE = 1.32                        # line height as a multiple of the font size


@lru_cache(maxsize=8)
def _font(bold: bool) -> FT2Font:
    font = FT2Font(findfont(FontProperties(family="DejaVu Sans", weight="bold" if bold else "normal")))
    font.set_size(100, 72)
    return font


@lru_cache(maxsize=4096)
def _advance_pt(char: str, bold: bool) -> float:
    """The width of ``char`` at 1 pt (the font's advance, unhinted as in the PDF)."""
    return _font(bold).load_char(ord(char), flags=LoadFlags.NO_HINTING).linearHoriAdvance / 65536 / 100


def _width_pt(text: str, size: float, bold: bool = False) -> float:
    # 3 % to spare: kerning and the PDF's rounding never push a line over its column
    return 1.03 * size * sum(_advance_pt(c, bold) for c in text)


def wrap(text: str, width_pt: float, size: float, bold: bool = False) -> list[str]:
    """``text`` broken into lines no wider than ``width_pt`` (measured with the PDF's font)."""
    lines: list[str] = []
    for paragraph in str(text).split("\n"):
        line = ""
        for word in paragraph.split(" "):
            while _width_pt(word, size, bold) > width_pt and len(word) > 1:   # a word wider than the column
                cut = max(1, next((i for i in range(len(word), 0, -1)
                                   if _width_pt(word[:i], size, bold) <= width_pt), 1))
                if line:
                    lines.append(line)
                    line = ""
                lines.append(word[:cut])
                word = word[cut:]
            candidate = f"{line} {word}" if line else word
            if _width_pt(candidate, size, bold) <= width_pt:
                line = candidate
            else:
                lines.append(line)
                line = word
        lines.append(line)
    return lines


class _Pages:
    """Lays blocks top to bottom on A4 pages; a block that does not fit starts the next page."""

    def __init__(self, pdf: PdfPages, header: str) -> None:
        self.pdf, self.header = pdf, header
        self.fig = None
        self.number = 0
        self.width_in = A4_IN[0] - 2 * MARGIN_IN[0]

    def _new_page(self) -> None:
        self.close_page()
        self.fig = plt.figure(figsize=A4_IN)
        self.number += 1
        self.y_in = MARGIN_IN[1]
        self.fig.text(MARGIN_IN[0] / A4_IN[0], 1 - 0.4 / A4_IN[1], self.header, fontsize=8, color="#666666")
        self.fig.text(1 - MARGIN_IN[0] / A4_IN[0], 0.35 / A4_IN[1], f"page {self.number}", fontsize=8,
                      color="#666666", ha="right")

    def close_page(self) -> None:
        if self.fig is not None:
            self.pdf.savefig(self.fig)
            plt.close(self.fig)
            self.fig = None

    def _room(self, height_in: float) -> None:
        if self.fig is None or (self.y_in + height_in > A4_IN[1] - MARGIN_IN[2] and self.y_in > MARGIN_IN[1]):
            self._new_page()

    def _text(self, x_in: float, y_in: float, text: str, size: float, **style) -> None:
        assert self.fig is not None
        self.fig.text(x_in / A4_IN[0], 1 - y_in / A4_IN[1], text, fontsize=size, va="top", **style)

    def _box(self, x_in: float, y_in: float, w_in: float, h_in: float, fill: str | None) -> None:
        assert self.fig is not None
        self.fig.add_artist(Rectangle((x_in / A4_IN[0], 1 - (y_in + h_in) / A4_IN[1]), w_in / A4_IN[0],
                                      h_in / A4_IN[1], transform=self.fig.transFigure, linewidth=0.5,
                                      edgecolor="#999999", facecolor=fill or "none"))

    def add(self, block: Block) -> None:
        if isinstance(block, PageBreak):
            self._new_page()
        elif isinstance(block, Heading):
            size = {1: 18.0, 2: 13.5}.get(block.level, 11.5)
            self._room(size * LINE / 72 * 2 + 0.9)         # never a heading alone at the foot of a page
            self.y_in += 0.12 if block.level > 1 and self.y_in > MARGIN_IN[1] else 0
            self._text(MARGIN_IN[0], self.y_in, block.text, size, fontweight="bold")
            self.y_in += size * LINE / 72 + 0.08
        elif isinstance(block, Text):
            for line in wrap(block.text, self.width_in * 72, block.size):
                self._room(block.size * LINE / 72)
                self._text(MARGIN_IN[0], self.y_in, line, block.size, color=block.colour)
                self.y_in += block.size * LINE / 72
            self.y_in += 0.06
        elif isinstance(block, Table):
            self._table(block)
        elif isinstance(block, Chart):
            self._chart(block)

    def _table(self, table: Table) -> None:
        total = sum(table.widths)
        widths = [w / total * self.width_in for w in table.widths]
        pad_in, line_in = 0.05, table.size * LINE / 72

        def cells(row: list[str], bold: bool) -> list[list[str]]:
            return [wrap(c, (w - 2 * pad_in) * 72, table.size, bold) for c, w in zip(row, widths, strict=True)]

        head = cells(table.head, True)
        head_h = max(len(c) for c in head) * line_in + 2 * pad_in

        def draw(row_cells: list[list[str]], height: float, bold: bool, fill: str | None) -> None:
            x = MARGIN_IN[0]
            for lines, w in zip(row_cells, widths, strict=True):
                self._box(x, self.y_in, w, height, fill)
                self._text(x + pad_in, self.y_in + pad_in, "\n".join(lines), table.size,
                           fontweight="bold" if bold else "normal", linespacing=LINE * 0.87)
                x += w
            self.y_in += height

        self._room(head_h + line_in + 2 * pad_in)
        draw(head, head_h, True, "#e8e8e8")
        for row in table.rows:
            body = cells(row, False)
            height = max(len(c) for c in body) * line_in + 2 * pad_in
            if self.y_in + height > A4_IN[1] - MARGIN_IN[2]:
                self._new_page()
                draw(head, head_h, True, "#e8e8e8")   # a table carried over repeats its head
            draw(body, height, False, None)
        self.y_in += 0.15

    def _chart(self, chart: Chart) -> None:
        self._room(CHART_IN)
        assert self.fig is not None
        self._text(MARGIN_IN[0], self.y_in, chart.title, 12.5, fontweight="bold")
        top_in, axes_in = self.y_in + 0.4, 3.05
        ax = self.fig.add_axes([(MARGIN_IN[0] + 0.55) / A4_IN[0], 1 - (top_in + axes_in) / A4_IN[1],
                                (self.width_in - 0.7) / A4_IN[0], axes_in / A4_IN[1]])
        chart.draw(ax)
        self.y_in += CHART_IN


def render_pdf(document: Document, out: Path) -> Path:
    with PdfPages(out) as pdf:
        pages = _Pages(pdf, document.title)
        for block in document.blocks:
            pages.add(block)
        pages.close_page()
        info = pdf.infodict()
        info["Title"] = document.title
        info["Creator"] = "Magupta (python -m profiles)"
    return Path(out)


def chart_png(chart: Chart) -> bytes:
    """The chart alone, as the HTML shows it."""
    fig = plt.figure(figsize=(9.0, 4.6), dpi=100)
    ax = fig.add_axes([0.08, 0.36, 0.9, 0.58])
    chart.draw(ax)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def render_html(document: Document, out: Path) -> Path:
    parts = []
    for block in document.blocks:
        if isinstance(block, Heading):
            level = min(3, block.level)
            parts.append(f"<h{level}>{html.escape(block.text)}</h{level}>")
        elif isinstance(block, Text):
            parts.append("<p>" + html.escape(block.text).replace("\n", "<br>") + "</p>")
        elif isinstance(block, Table):
            head = "".join(f"<th>{html.escape(h)}</th>" for h in block.head)
            body = "".join("<tr>" + "".join(f"<td>{html.escape(c).replace(chr(10), '<br>')}</td>" for c in row)
                           + "</tr>" for row in block.rows)
            parts.append(f"<table><tr>{head}</tr>{body}</table>")
        elif isinstance(block, Chart):
            image = base64.b64encode(chart_png(block)).decode("ascii")
            parts.append(f'<figure><figcaption>{html.escape(block.title)}</figcaption>'
                         f'<img alt="{html.escape(block.title)}" src="data:image/png;base64,{image}"></figure>')
    Path(out).write_text(f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(document.title)}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#111;line-height:1.35}}
table{{border-collapse:collapse;margin:0.6em 0 1.2em}}td,th{{border:1px solid #bbb;padding:4px 8px;font-size:14px;
vertical-align:top;text-align:left}}th{{background:#eee}}img{{max-width:100%}}
figure{{margin:1.5em 0}}figcaption{{font-weight:bold;font-size:17px}}</style></head><body>
{chr(10).join(parts)}
</body></html>
""", encoding="utf-8")
    return Path(out)


def render(document: Document, out: Path) -> Path:
    """Write ``document`` as ``out``'s suffix says: .pdf, or .html (anything else is refused)."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".pdf", ".html", ".htm"):
        raise ValueError(f"{out}: write the report as .pdf or .html")
    try:
        return render_pdf(document, out) if suffix == ".pdf" else render_html(document, out)
    finally:
        plt.close("all")


def legend_below(ax: Axes, columns: int = 2) -> None:
    """The legend under the axes (it never covers a point), inside the chart's own space."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.0, -0.17), ncol=columns, fontsize=9,
                  frameon=False, handlelength=2.6, columnspacing=1.6)


# --- the progress report ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Panel:
    title: str
    unit: str
    measures: tuple[str, ...]            # keys of profiles.history.MEASURES
    names: tuple[str, ...]               # what the legend calls each


PANELS = [
    Panel("Walking speed over the Temple of Magupta", "km/h", ("walking_speed_kmh",), ("walking",)),
    Panel("Reach height of the wrist above the floor", "m", ("reach_left_m", "reach_right_m"), ("left", "right")),
    Panel("Neck rotation, left to right (CROM)", "deg", ("crom_rotation_deg",), ("rotation",)),
    Panel("Neck flexion-extension and lateral flexion", "deg", ("crom_flexion_deg", "crom_lateral_deg"),
          ("flexion-extension", "lateral flexion")),
    Panel("Relaxation after a reach", "s", ("relax_s",), ("relaxation",)),
    Panel("Smooth head movements", "count", ("smooth_movements",), ("smooth movements",)),
]
COLOURS = ["#1f5fbf", "#d9480f", "#2b8a3e", "#7048e8"]
GAME_NAMES = {"temple_of_magupta": "Temple", "face_of_cronos": "Cronos", "three_wind_gods": "Wind Gods"}
OLDER_MARK = "*"


def series(rows: list[SessionRow], measure: Measure) -> list[tuple[int, float, bool]]:
    """(session number, value, older measure?) for every session where the game measured it."""
    out = []
    for number, row in enumerate(rows, start=1):
        found = session_value(row, measure)
        if found is not None:
            out.append((number, found.value, found.older))
    return out


def _comparable(points: list[tuple[int, float, bool]]) -> tuple[list[tuple[int, float]], bool]:
    """The points of one kind of measure: the study's where there are any, else the older one's."""
    new = [(n, v) for n, v, older in points if not older]
    if new:
        return new, False
    return [(n, v) for n, v, _ in points], bool(points)


UNIT_GLYPHS = {"deg": "°", "uV": "µV", "count": ""}
DIGITS = {"m": 2, "km/h": 2, "deg": 1, "s": 1, "cm": 1, "count": 1, "uV": 1}


def unit_text(unit: str) -> str:
    """The unit as printed: '°' for deg, 'µV' for uV."""
    return UNIT_GLYPHS.get(unit, unit)


def axis_unit(unit: str) -> str:
    """The unit as an axis label: 'degrees' for deg (a lone ° reads as a smudge), 'µV' for uV."""
    return {"deg": "degrees", "count": "count"}.get(unit, unit_text(unit))


def fmt(value: float | None, unit: str = "", sign: bool = False, digits: int | None = None) -> str:
    """``value`` with the unit's digits and glyph: fmt(134.58, 'deg') -> '134.6°', fmt(2.0309, 'm') -> '2.03 m'."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    text = f"{value:{'+' if sign else ''}.{DIGITS.get(unit, 2) if digits is None else digits}f}"
    if unit == "count":
        text = text.rstrip("0").rstrip(".") if "." in text else text
    glyph = unit_text(unit)
    return text + ("" if not glyph else glyph if glyph == "°" else f" {glyph}")


def _draw_panel(ax: Axes, rows: list[SessionRow], profile: Profile, panel: Panel) -> None:
    weeks = [r.week for r in rows]
    # Alternate weeks shaded, their label at the top: the sessions of a week read as one group.
    start, shade = 0, True
    for index in range(1, len(rows) + 1):
        if index == len(rows) or weeks[index] != weeks[start]:
            if shade:
                ax.axvspan(start + 0.5, index + 0.5, color="#eef0f3", zorder=0)
            shade = not shade
            ax.text((start + index + 1) / 2, 1.0, weeks[start].replace("-", " "), transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=8, color="#555555")
            start = index
    values: list[float] = []
    drawn = False
    for number, (colour, key, name) in enumerate(zip(COLOURS, panel.measures, panel.names, strict=False)):
        measure = MEASURES[key]
        points = series(rows, measure)
        if not points:
            continue
        drawn = True
        new = [(n, v) for n, v, older in points if not older]
        old = [(n, v) for n, v, older in points if older]
        values += [v for _, v, _ in points]
        if new:
            ax.plot(*zip(*new, strict=True), "o-", color=colour, linewidth=2, markersize=6, zorder=3,
                    label=f"{name}, per session")
        if old:
            ax.plot(*zip(*old, strict=True), "o:", color=colour, markerfacecolor="white", markersize=6, zorder=3,
                    label=f"{name}, older measure{OLDER_MARK}")
        comparable, _ = _comparable(points)
        week_points = weekly_means([(rows[n - 1].week, v) for n, v in comparable])
        if len(week_points) > 1:
            centres: dict[str, list[int]] = {}
            for n, _ in comparable:
                centres.setdefault(rows[n - 1].week, []).append(n)
            ax.plot([statistics.fmean(centres[w]) for w, *_ in week_points], [m for _, m, _, _ in week_points], "s--",
                    color=colour, alpha=0.55, markersize=7, zorder=2, label=f"{name}, week mean")
        if measure.parameter:
            baseline, goal = profile.baseline(measure.parameter), profile.goal(measure.parameter)
            values += [baseline, goal]
            ax.axhline(baseline, color=colour, linestyle=":", linewidth=1.5,
                       label=f"{name} baseline {fmt(baseline, measure.unit)}")
            ax.axhline(goal, color=colour, linestyle="-.", linewidth=1.5,
                       label=f"{name} goal {fmt(goal, measure.unit)}")
        # +15 % is progress only where more is better (a relaxation time that grows 15 % is not).
        mark = first_clinical_progress(comparable) if measure.better == "higher" else None
        if mark is not None:
            ax.axvline(mark, color=colour, linestyle="--", alpha=0.7, linewidth=1.2)
            ax.annotate("+15 %", (mark, 0.04 + 0.09 * number), xycoords=("data", "axes fraction"), xytext=(4, 0),
                        textcoords="offset points", color=colour, fontsize=10, fontweight="bold")
    ax.set_ylabel(axis_unit(panel.unit), fontsize=10)
    ax.set_xlabel("session (\u2020 cut off before closing)" if any(not r.closed for r in rows) else "session",
                  fontsize=10)
    ax.tick_params(labelsize=9)
    ax.grid(alpha=0.3, zorder=1)
    if rows:
        ax.set_xlim(0.5, len(rows) + 0.5)
        step = max(1, math.ceil(len(rows) / 20))
        ticks = list(range(1, len(rows) + 1, step))
        ax.set_xticks(ticks, [f"{t}" + ("" if rows[t - 1].closed else "\u2020") for t in ticks])
    if values:
        low, high = min(values), max(values)
        pad = (high - low) * 0.12 or abs(high) * 0.05 or 1.0
        ax.set_ylim(low - pad, high + pad)
    if drawn:
        legend_below(ax)
    else:
        ax.text(0.5, 0.5, "not measured yet", transform=ax.transAxes, ha="center", va="center", color="#777777",
                fontsize=12)


def _period(rows: list[SessionRow]) -> str:
    dates = [r.started.date() for r in rows if r.started]
    if not dates:
        return "no sessions yet"
    weeks = len({r.week for r in rows if r.started})
    days = (max(dates) - min(dates)).days + 1
    span = f"{days} day{'s' * (days != 1)}, {weeks} ISO week{'s' * (weeks != 1)}"
    return f"{min(dates).isoformat()} to {max(dates).isoformat()} ({span})"


SHORT_LABELS = {"walking_speed_kmh": "Walking speed", "reach_left_m": "Reach height, left",
                "reach_right_m": "Reach height, right", "crom_rotation_deg": "Neck rotation arc (CROM)",
                "crom_flexion_deg": "Neck flexion-extension arc", "crom_lateral_deg": "Neck lateral flexion arc"}
SUMMARY = ("walking_speed_kmh", "reach_left_m", "reach_right_m", "crom_rotation_deg", "crom_flexion_deg",
           "crom_lateral_deg")


def summary_table(rows: list[SessionRow], profile: Profile) -> tuple[Table, bool]:
    """Per parameter: baseline first -> now, goal, first and last week's mean, the change, the goal, the +15 % mark."""
    first_baselines = profile.first_baselines()
    body, any_older = [], False
    for key in SUMMARY:
        measure = MEASURES[key]
        assert measure.parameter is not None
        unit = measure.unit
        baseline, goal = profile.baseline(measure.parameter), profile.goal(measure.parameter)
        start = first_baselines.get(measure.parameter, baseline)
        comparable, older = _comparable(series(rows, measure))
        any_older |= older
        mark = OLDER_MARK if older else ""
        weeks = weekly_means([(rows[n - 1].week, v) for n, v in comparable])
        baselines = f"{fmt(start, unit)} \u2192 {fmt(baseline, unit)}"
        if not weeks:
            body.append([SHORT_LABELS[key], baselines, fmt(goal, unit), "-", "-", "not measured yet", "-", "-", "-"])
            continue
        first_w, last_w = weeks[0][1], weeks[-1][1]
        change = (f"{fmt(last_w - first_w, unit, sign=True)} ({(last_w - first_w) / first_w:+.0%})"
                  if len(weeks) > 1 and first_w else "one week only")
        to_goal = (f"reached ({fmt(last_w - goal, unit, sign=True)})" if last_w >= goal
                   else f"{fmt(goal - last_w, unit)} to go")
        session_mark = first_clinical_progress(comparable)
        body.append([f"{SHORT_LABELS[key]}{mark}", baselines, fmt(goal, unit), fmt(first_w, unit) + mark,
                     fmt(last_w, unit) + mark, change, fmt(last_w - start, unit, sign=True), to_goal,
                     f"session {session_mark}" if session_mark else "not yet"])
    head = ["parameter", "baseline: first \u2192 now", "goal", "first week", "last week", "change, first to last week",
            "last week vs first baseline", "last week vs goal", "+15 % over the first session"]
    return Table(head, body, [1.95, 1.75, 0.9, 0.95, 0.95, 1.4, 1.1, 1.2, 1.0], size=8.5), any_older


#: The instruments the study took before and after the weeks of gaming (7.5.1.4); the others after only.
PRE_POST = ("walk_6min_m", "pdi", "pain_vas_cm")


def _latest(entries: list[dict], instrument: str, phase: str) -> dict | None:
    found = [e for e in entries if e["instrument"] == instrument and e["phase"] == phase]
    return max(found, key=lambda e: e["date"]) if found else None


def _score(value: float | None, unit: str) -> str:
    return "-" if value is None else f"{value:g}" + (f" {unit}" if unit else "")


def outcome_tables(profile: Profile) -> tuple[Table | None, Table | None]:
    """(the pre -> post table, the post-test questionnaires); None where nothing was entered."""
    values = pre_post(profile.outcomes)
    entries = profile.outcomes
    changes: list[list[str]] = []
    questionnaires: list[list[str]] = []
    any_other = False
    for name, spec in INSTRUMENTS.items():
        if name not in values:
            continue
        pre, post = values[name]
        others = [e for e in entries if e["instrument"] == name and not e["phase"]]
        other_text = ", ".join(f"{_score(e['value'], spec.unit)} ({e['date']})" for e in others[-3:])
        any_other |= bool(others)
        if name in PRE_POST or pre is not None:
            pre_e, post_e = _latest(entries, name, "pre"), _latest(entries, name, "post")
            pre_text = f"{_score(pre, spec.unit)} ({pre_e['date']})" if pre_e and pre is not None else "-"
            post_text = f"{_score(post, spec.unit)} ({post_e['date']})" if post_e and post is not None else "-"
            if pre is not None and post is not None:
                change = round(post - pre, 3)
                better = change > 0 if spec.better == "higher" else change < 0
                verdict = "no change" if change == 0 else ("better" if better else "worse")
                change_text = f"{change:+g}{' ' + spec.unit if spec.unit else ''}, {verdict}"
            else:
                change_text = ("needs the post-test" if pre is not None else "needs the pre-test" if post is not None
                               else "no pre- or post-test")
            changes.append([spec.label, pre_text, post_text, change_text, other_text or "-"])
        else:
            when = _latest(entries, name, "post") or (others[-1] if others else None)
            shown = post if post is not None else (when["value"] if when else None)
            low, high = spec.low, spec.high
            if when and when.get("items") and spec.items < 0:   # a CEGEQ subscale runs over its own items
                low, high = spec.item_low * len(when["items"]), spec.item_high * len(when["items"])
            questionnaires.append([spec.label, f"{_score(shown, spec.unit)} of {low:g}-{high:g}"
                                   + (f" ({when['date']})" if when else "")])
    first = None
    if changes:
        head = ["instrument", "pre-test", "post-test", "change pre \u2192 post", "other entries"]
        widths = [2.0, 1.7, 1.7, 1.7, 1.6]
        if not any_other:                      # the column only when there is something in it
            changes, head, widths = [c[:-1] for c in changes], head[:-1], widths[:-1]
        first = Table(head, changes, widths, size=8.5)
    second = None
    if questionnaires:
        half = (len(questionnaires) + 1) // 2   # two questionnaires to a row
        rows = [questionnaires[i] + (questionnaires[i + half] if i + half < len(questionnaires) else ["", ""])
                for i in range(half)]
        second = Table(["questionnaire (post-test)", "score", "questionnaire (post-test)", "score"], rows,
                       [2.0, 1.7, 2.0, 1.7], size=8.5)
    return first, second


def _value_cell(row: SessionRow, keys: Sequence[str]) -> str:
    texts = []
    for key in keys:
        found = session_value(row, MEASURES[key])
        unit = MEASURES[key].unit
        if found is None:
            texts.append("-")
        else:
            texts.append(fmt(found.value, unit).split(" ")[0] + (OLDER_MARK if found.older else ""))
    return " / ".join(texts)


def sessions_table(rows: list[SessionRow]) -> Table:
    body = []
    for number, row in enumerate(rows, start=1):
        date = row.started.strftime("%Y-%m-%d %H:%M") if row.started else "?"
        games = ", ".join(f"{GAME_NAMES.get(g, g)} \u00d7{len(row.runs.get(g, []))}"
                          + (f" (+{n - len(row.runs.get(g, []))} aborted)" if n > len(row.runs.get(g, [])) else "")
                          for g, n in sorted(row.plays.items())) or "-"
        body.append([str(number), date, row.week, "yes" if row.closed else "cut off", games,
                     _value_cell(row, ["walking_speed_kmh"]), _value_cell(row, ["reach_left_m", "reach_right_m"]),
                     _value_cell(row, ["crom_rotation_deg"]),
                     _value_cell(row, ["crom_flexion_deg", "crom_lateral_deg"])])
    head = ["#", "date (UTC)", "ISO week", "closed", "games finished (runs)", "walking km/h", "reach L / R m",
            "rotation arc", "flexion / lateral arc"]
    return Table(head, body, [0.4, 1.45, 1.2, 0.8, 1.95, 0.95, 1.15, 0.95, 1.2], size=8.5)


def _what(what: str) -> str:
    kind, _, name = what.partition(".")
    label = PARAMETERS[name].label if name in PARAMETERS else name
    return f"{label}: {kind}"


def changes_table(profile: Profile) -> Table | None:
    body = []
    for change in profile.history:
        what = str(change.get("what", ""))
        if not what.startswith(("baseline.", "goal.")):
            continue
        unit = PARAMETERS[what.partition(".")[2]].unit if what.partition(".")[2] in PARAMETERS else ""
        old, new = change.get("old"), change.get("new")
        body.append([str(change.get("when", ""))[:16].replace("T", " "), _what(what),
                     fmt(old, unit) if isinstance(old, (int, float)) else "-",
                     fmt(new, unit) if isinstance(new, (int, float)) else str(new), str(change.get("why", ""))])
    if not body:
        return None
    return Table(["when (UTC)", "what", "old", "new", "why"], body, [1.45, 2.3, 0.9, 0.9, 3.2], size=8.5)


def _older_note(rows: list[SessionRow]) -> str:
    kinds = sorted({f"{m.label[0].lower()}{m.label[1:]}: {m.older_means}" for m in MEASURES.values()
                    if m.older and any((found := session_value(r, m)) and found.older for r in rows)})
    return (f"{OLDER_MARK} older measure, from sessions recorded before the study's measures: " + "; ".join(kinds)
            + ". It is shown apart and never averaged with the study's measure.")


def progress_document(profile: Profile, rows: list[SessionRow], made: datetime | None = None) -> Document:
    """The report's content, for :func:`render` (PDF or HTML)."""
    made = made or datetime.now(timezone.utc)
    cut = sum(not r.closed for r in rows)
    doc = Document(f"Magupta progress report \u00b7 {profile.patient} ({profile.alias})")
    add = doc.blocks.append
    add(Heading(f"Progress report: {profile.alias}"))
    add(Text(f"Patient (pseudonym): {profile.patient}     Alias: {profile.alias}", size=11.5))
    add(Text(f"Period: {_period(rows)}", size=11.5))
    add(Text(f"Sessions: {len(rows)}" + (f" ({cut} cut off before closing)" if cut else ""), size=11.5))
    add(Text(f"Report made {made.strftime('%Y-%m-%d %H:%M UTC')}", size=9, colour="#555555"))
    add(Heading("Change against baseline and goal", 2))
    table, summary_older = summary_table(rows, profile)
    older = any(found.older for row in rows for m in MEASURES.values() if (found := session_value(row, m)))
    add(table)
    add(Text("Values are the study's measures (reference 7.5.1.4): walking speed as the mean over each Temple game, "
             "reach as the mean of each reach's highest wrist position above the floor, the neck's range as the "
             "mean arc from one side to the other; a session's value is the mean over its runs, a week's the mean "
             "over its sessions. A progression of 15 % over the first session counts as clinically relevant.",
             size=8.5, colour="#333333"))
    if older:
        add(Text(_older_note(rows) + (" Where a parameter has sessions of both kinds, this summary uses the study's "
                                  "measure alone: its first week is the first with the study's measure."
                                  if not summary_older else ""), size=8.5, colour="#333333"))
    add(Heading("Clinical outcomes", 2))
    changes, questionnaires = outcome_tables(profile)
    if changes is None and questionnaires is None:
        add(Text(f"None entered yet: python -m profiles outcome {profile.patient} walk_6min_m --value 445 "
                 "--date YYYY-MM-DD --phase pre", size=9.5))
    for table_ in (changes, questionnaires):
        if table_ is not None:
            add(table_)
    add(PageBreak())                            # the charts two to a page, from the top of one
    for panel in PANELS:
        add(Chart(f"{panel.title}" + (f" ({unit_text(panel.unit)})" if panel.unit != "count" else ""),
                  lambda ax, panel=panel: _draw_panel(ax, rows, profile, panel)))
    add(Text("Dotted: baseline; dash-dot: goal; squares: week means; dashed vertical: the first session 15 % above "
             "session 1. Shaded bands group the sessions of one ISO week." + (f" Open circles ({OLDER_MARK}): the "
             "older measure." if older else ""), size=8.5, colour="#333333"))
    add(Heading("Sessions", 2))
    add(sessions_table(rows))
    if older:
        add(Text(_older_note(rows), size=8.5, colour="#333333"))
    add(Heading("Changes of baselines and goals", 2))
    changes_ = changes_table(profile)
    add(changes_ if changes_ else Text("none yet"))
    add(Heading("Baselines and goals of every parameter", 2))
    add(baselines_table(profile))
    return doc


def baselines_table(profile: Profile) -> Table:
    """Every parameter's baseline and goal (the EMG levels too)."""
    return Table(["parameter", "baseline", "goal", "minimum difference for a new baseline"],
                 [[p.label, fmt(profile.baseline(n), p.unit), fmt(profile.goal(n), p.unit),
                   fmt(profile.threshold(n), p.unit)] for n, p in PARAMETERS.items()], [3, 1.5, 1.5, 2.0])


def build_report(profile: Profile, sessions_dir: Path, out: Path) -> Path:
    """Write the progress report to ``out`` (.pdf or .html) and return its path."""
    return render(progress_document(profile, session_rows(sessions_dir)), out)


__all__ = ["CLINICAL_PROGRESS", "Chart", "Document", "Heading", "PageBreak", "Table", "Text", "build_report",
           "first_clinical_progress", "fmt", "progress_document", "render", "unit_text", "weekly_means"]
