"""A small document model (headings, text, tables, figures) written as self-contained HTML and Markdown.

HTML embeds its own CSS, plotly's script once, every interactive figure as plotly JSON (its PNG kept in a
<noscript> fallback) and every other figure as a base64 PNG, so the page fetches nothing; Markdown links
the PNGs, written beside it in `figures/`.
"""

from __future__ import annotations

import base64
import html
import io
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import plotly.graph_objects as go
import plotly.offline
from matplotlib.figure import Figure

from results import dataset
from results.constraints import format_value

FIGURE_DPI = 110
CSS = """
body { font-family: -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif; color: #222;
       max-width: 1320px; margin: 2em auto; padding: 0 1.2em; line-height: 1.45; }
h1 { border-bottom: 3px solid #2ca02c; padding-bottom: .3em; }
h2 { border-bottom: 1px solid #ddd; padding-bottom: .2em; margin-top: 2em; }
figure { margin: 1.2em 0; text-align: center; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: .9em; color: #555; margin-top: .4em; }
table { border-collapse: collapse; margin: .8em 0; font-size: .88em; }
th, td { border: 1px solid #ddd; padding: .3em .6em; text-align: right; }
th { white-space: normal; vertical-align: bottom; }
td { white-space: nowrap; }
td.text { white-space: normal; }
tr.reference td { background: #fff0fa; font-weight: 600; }
th { background: #f3f5f7; }
td.text, th.text { text-align: left; }
tr:nth-child(even) td { background: #fafafa; }
pre { background: #f6f8fa; padding: .8em; overflow-x: auto; font-size: .85em; }
.lead { font-size: 1.05em; background: #f3f9f3; border-left: 4px solid #2ca02c; padding: .6em 1em; }
nav ul { columns: 2; }
.scroll { overflow-x: auto; max-width: 100%; }
.plot { width: 100%; border: 1px solid #eee; }
"""
PLOT_CONFIG = {"displaylogo": False, "responsive": True, "toImageButtonOptions": {"format": "png"}}
"""plotly's options for every interactive figure: no link out, resized with the page."""


@dataclass
class Table:
    """A table from a DataFrame; floats are shown with 4 significant digits."""

    frame: pd.DataFrame


@dataclass
class Image:
    """A figure with a file stem and a caption: a matplotlib figure rendered to PNG once, and, where
    there is one, its interactive version as plotly JSON (what report.html shows). Without a PNG the
    figure is report.html's alone."""

    name: str
    png: bytes | None
    caption: str
    plot: str | None = None
    plot_caption: str | None = None
    """The caption under the interactive version, where it reads differently from the PNG's."""


@dataclass
class Document:
    """Blocks in order: ("h1" | "h2" | "p" | "lead" | "pre", text), Table or Image."""

    title: str
    blocks: list = field(default_factory=list)

    def heading(self, text: str) -> None:
        """A section heading (level 2)."""
        self.blocks.append(("h2", text))

    def text(self, text: str, lead: bool = False) -> None:
        """A paragraph; `**bold**` and `code` marks are kept in both formats."""
        self.blocks.append(("lead" if lead else "p", text))

    def pre(self, text: str) -> None:
        """Preformatted text (config, summaries)."""
        self.blocks.append(("pre", text))

    def table(self, frame: pd.DataFrame) -> None:
        """A table."""
        self.blocks.append(Table(frame))

    def figure(
        self,
        name: str,
        fig: Figure | None,
        caption: str,
        plot: go.Figure | None = None,
        plot_caption: str | None = None,
    ) -> None:
        """A figure, rendered to PNG now; `plot`, its interactive version for the HTML (then `fig` may be
        None: an interactive figure only, which the Markdown names but cannot show), captioned
        `plot_caption` where given."""
        png = None
        if fig is not None:
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=FIGURE_DPI)
            png = buf.getvalue()
        self.blocks.append(Image(name, png, caption, None if plot is None else plot.to_json(), plot_caption))

    @property
    def images(self) -> list[Image]:
        """Every figure with a PNG, in order."""
        return [b for b in self.blocks if isinstance(b, Image) and b.png is not None]

    def html(self) -> str:
        """The whole page as one self-contained HTML string."""
        toc = "".join(
            f'<li><a href="#{_anchor(t)}">{html.escape(t)}</a></li>'
            for kind, t in (b for b in self.blocks if isinstance(b, tuple))
            if kind == "h2"
        )
        body = []
        for b in self.blocks:
            if isinstance(b, Table):
                body.append(_html_table(b.frame))
            elif isinstance(b, Image):
                body.append(_html_figure(b))
            else:
                kind, text = b
                if kind == "h2":
                    body.append(f'<h2 id="{_anchor(text)}">{html.escape(text)}</h2>')
                elif kind == "pre":
                    body.append(f"<pre>{html.escape(text)}</pre>")
                else:
                    cls = ' class="lead"' if kind == "lead" else ""
                    body.append(f"<p{cls}>{_inline(text)}</p>")
        interactive = any(isinstance(b, Image) and b.plot for b in self.blocks)
        script = f"<script>{plotly.offline.get_plotlyjs()}</script>" if interactive else ""
        return (
            f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{html.escape(self.title)}</title><style>{CSS}</style>{script}</head><body>"
            f"<h1>{html.escape(self.title)}</h1><nav><ul>{toc}</ul></nav>"
            + "\n".join(body)
            + "</body></html>\n"
        )

    def markdown(self, figure_dir: str = "figures") -> str:
        """The page as Markdown, linking figures as `figure_dir/<name>.png`."""
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            if isinstance(b, Table):
                out += [_md_table(b.frame), ""]
            elif isinstance(b, Image) and b.png is None:
                out += [f"*{b.caption}* (an interactive figure: see report.html)", ""]
            elif isinstance(b, Image):
                out += [f"![{b.caption}]({figure_dir}/{b.name}.png)", "", f"*{b.caption}*", ""]
            else:
                kind, text = b
                if kind == "h2":
                    out += [f"## {text}", ""]
                elif kind == "pre":
                    out += ["```", text, "```", ""]
                else:
                    out += [("> " if kind == "lead" else "") + text, ""]
        return "\n".join(out)

    def write(self, out_dir: Path) -> dict[str, Path]:
        """Write report.html, report.md and figures/*.png under out_dir; returns their paths."""
        figures = out_dir / "figures"
        for img in self.images:  # each file atomically (results.dataset): an OS error leaves no half file
            dataset.write_bytes(figures / f"{img.name}.png", img.png)
        figures.mkdir(parents=True, exist_ok=True)
        paths = {"html": out_dir / "report.html", "markdown": out_dir / "report.md", "figures": figures}
        dataset.write_bytes(paths["html"], self.html().encode())
        dataset.write_bytes(paths["markdown"], self.markdown().encode())
        return paths


fmt = format_value
"""A cell: results.constraints.format_value, the one cell format of `run`, `analyse` and `report`."""


def _anchor(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _inline(text: str) -> str:
    """Escape, then turn `code` and **bold** into tags."""
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", t)


def _img(b: Image) -> str:
    data = base64.b64encode(b.png).decode()
    return f'<img alt="{html.escape(b.caption)}" src="data:image/png;base64,{data}">'


def _html_figure(b: Image) -> str:
    """A figure: its plotly div and script (the PNG in <noscript>), else its PNG."""
    caption = (
        f"<figcaption>{_inline(b.plot_caption if b.plot and b.plot_caption else b.caption)}</figcaption>"
    )
    if b.plot is None:
        return f'<figure id="fig-{b.name}">{_img(b)}{caption}</figure>'
    spec = json.loads(b.plot)
    height = spec.get("layout", {}).get("height", 450)
    data = b.plot.replace("</", "<\\/")  # no "</script>" inside the script
    fallback = f"<noscript>{_img(b)}</noscript>" if b.png is not None else ""
    return (
        f'<figure id="fig-{b.name}"><div id="plot-{b.name}" class="plot" style="height:{height}px"></div>'
        f"{fallback}{caption}</figure><script>(function() {{ const f = {data}; "
        f'Plotly.newPlot("plot-{b.name}", f.data, f.layout, {json.dumps(PLOT_CONFIG)}); }})();</script>'
    )


def _html_table(frame: pd.DataFrame) -> str:
    text_cols = {
        c
        for c in frame.columns
        if not pd.api.types.is_numeric_dtype(frame[c]) or pd.api.types.is_bool_dtype(frame[c])
    }
    head = "".join(
        f'<th class="{"text" if c in text_cols else "num"}">{html.escape(str(c)).replace("_", "_<wbr>")}</th>'
        for c in frame.columns
    )
    rows = "".join(
        ('<tr class="reference">' if str(r[0]).startswith("reference") else "<tr>")
        + "".join(
            f'<td class="{"text" if c in text_cols else "num"}">{_inline(fmt(v))}</td>'
            for c, v in zip(frame.columns, r, strict=True)
        )
        + "</tr>"
        for r in frame.itertuples(index=False)
    )
    return f'<div class="scroll"><table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table></div>'


def _md_table(frame: pd.DataFrame) -> str:
    def cell(v) -> str:
        return fmt(v).replace("|", "\\|")

    lines = [
        "| " + " | ".join(str(c) for c in frame.columns) + " |",
        "| " + " | ".join("---" for _ in frame.columns) + " |",
    ]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in frame.itertuples(index=False)]
    return "\n".join(lines)
