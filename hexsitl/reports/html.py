"""One self-contained HTML page: headings, text, tables, preformatted config and figures embedded as base64 PNG.

The page references nothing outside itself (no scripts, style sheets, fonts or links), so it
can be mailed, archived or opened offline. All text is escaped.
"""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass, field
from pathlib import Path

_STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 1200px; color: #222; line-height: 1.4; }
h1 { border-bottom: 2px solid #444; } h2 { border-bottom: 1px solid #999; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.6em; text-align: right; }
th { background: #eee; } td.text, th.text { text-align: left; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
p.note { color: #555; font-style: italic; }
"""


def cell(value, digits: int = 4) -> str:
    """A table cell's text: None and NaN as "-", floats with `digits` significant digits."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.{digits}g}"
    return str(value)


@dataclass(frozen=True)
class Text:
    """A paragraph (note=True: a grey italic remark)."""

    text: str
    note: bool = False


@dataclass(frozen=True)
class Pre:
    """Preformatted text, e.g. a run's config TOML."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table. header: (C,) column titles; rows: (R, C) cell values (formatted with `cell`)."""

    header: tuple
    rows: tuple
    caption: str = ""
    text_columns: tuple = (0,)


@dataclass(frozen=True)
class Image:
    """A PNG figure embedded as a data URI."""

    png: bytes
    caption: str = ""
    alt: str = "figure"


@dataclass
class Section:
    """A titled part of the page holding blocks in order (level 2 or 3 heading)."""

    title: str
    blocks: list = field(default_factory=list)
    level: int = 2

    def add(self, *blocks) -> Section:
        self.blocks.extend(blocks)
        return self


@dataclass
class Page:
    """The page: a title, an introduction and sections."""

    title: str
    intro: list = field(default_factory=list)
    sections: list = field(default_factory=list)

    def section(self, title: str, level: int = 2) -> Section:
        s = Section(title, level=level)
        self.sections.append(s)
        return s


def _block(b) -> str:
    e = html.escape
    if isinstance(b, Text):
        return f'<p class="note">{e(b.text)}</p>' if b.note else f"<p>{e(b.text)}</p>"
    if isinstance(b, Pre):
        return f"<pre>{e(b.text)}</pre>"
    if isinstance(b, Image):
        data = base64.b64encode(b.png).decode("ascii")
        cap = f"<figcaption>{e(b.caption)}</figcaption>" if b.caption else ""
        return f'<figure><img alt="{e(b.alt)}" src="data:image/png;base64,{data}">{cap}</figure>'
    if isinstance(b, Table):
        cls = lambda j: ' class="text"' if j in b.text_columns else ""  # noqa: E731
        head = "".join(f"<th{cls(j)}>{e(str(h))}</th>" for j, h in enumerate(b.header))
        body = "".join("<tr>" + "".join(f"<td{cls(j)}>{e(cell(v))}</td>" for j, v in enumerate(row)) + "</tr>"
                       for row in b.rows)
        cap = f"<caption>{e(b.caption)}</caption>" if b.caption else ""
        return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    raise TypeError(f"not a page block: {type(b).__name__}")


def render(page: Page) -> str:
    """The page as one HTML5 document (UTF-8)."""
    e = html.escape
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             f"<title>{e(page.title)}</title>", f"<style>{_STYLE}</style>", "</head>", "<body>",
             f"<h1>{e(page.title)}</h1>"]
    parts += [_block(b) for b in page.intro]
    for s in page.sections:
        parts.append(f"<h{s.level}>{e(s.title)}</h{s.level}>")
        parts += [_block(b) for b in s.blocks]
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def write_page(page: Page, path) -> Path:
    """Render the page to `path` (UTF-8); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(page), encoding="utf-8")
    return path


__all__ = ["Image", "Page", "Pre", "Section", "Table", "Text", "cell", "render", "write_page"]
