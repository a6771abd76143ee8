"""A self-contained HTML report: one `index.html` beside the images and videos it shows.

It works as a plain file (``file://``), with no server and no network: every asset is copied into
the report folder and linked by a relative path; the styles are inline; nothing is fetched. A small
inline script counts the images that decoded and writes the count into ``<body data-images-ok>``, so
a headless browser (and a person, through the banner it shows) can tell that the figures rendered.
"""

from __future__ import annotations

import html
import shutil
from dataclasses import dataclass, field
from pathlib import Path

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2rem auto; max-width: 1100px; color: #222; line-height: 1.45; }
h1 { margin-bottom: 0.2rem; } h2 { border-bottom: 1px solid #ddd; padding-bottom: 0.2rem; margin-top: 2.2rem; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.92rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: right; }
th:first-child, td:first-child { text-align: left; }
thead th { background: #f2f2f2; }
figure { display: inline-block; margin: 0.5rem 1rem 0.5rem 0; vertical-align: top; }
figure img, figure video { max-width: 520px; border: 1px solid #ddd; }
figcaption { font-size: 0.85rem; color: #555; max-width: 520px; }
pre { background: #f7f7f7; padding: 0.6rem; overflow-x: auto; font-size: 0.85rem; }
.note { background: #fff8e1; border-left: 4px solid #f0b400; padding: 0.5rem 0.8rem; }
#image-check { font-size: 0.85rem; color: #555; }
"""

_SCRIPT = """
window.addEventListener('load', function () {
  var images = Array.prototype.slice.call(document.images);
  var ok = images.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute('data-images-ok', String(ok));
  document.body.setAttribute('data-images-total', String(images.length));
  var banner = document.getElementById('image-check');
  if (banner) banner.textContent = ok + ' of ' + images.length + ' figures rendered.';
});
"""


@dataclass
class Table:
    """A table: a header row and body rows (cells are strings or numbers)."""

    header: list[str]
    rows: list[list]
    caption: str = ""


@dataclass
class Section:
    """One section of the report.

    Attributes:
        title: heading.
        text: paragraphs (plain text, escaped).
        tables: tables to show.
        images: (path, caption) of PNG/JPEG figures.
        videos: (path, caption) of mp4 rollouts.
        code: preformatted text (commands, versions).
        notes: highlighted remarks (e.g. smaller budgets than the paper's).
    """

    title: str
    text: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    images: list[tuple[Path, str]] = field(default_factory=list)
    videos: list[tuple[Path, str]] = field(default_factory=list)
    code: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def write_report(folder: str | Path, title: str, sections: list[Section], subtitle: str = "") -> Path:
    """Write ``folder/index.html`` and copy every image and video into ``folder/assets``; returns the page."""
    folder = Path(folder)
    assets = folder / "assets"
    assets.mkdir(parents=True, exist_ok=True)
    body = [f"<h1>{html.escape(title)}</h1>"]
    if subtitle:
        body.append(f"<p>{html.escape(subtitle)}</p>")
    body.append('<p id="image-check"></p>')
    used: set[str] = set()
    for section in sections:
        body.append(f"<h2>{html.escape(section.title)}</h2>")
        body += [f'<p class="note">{html.escape(n)}</p>' for n in section.notes]
        body += [f"<p>{html.escape(t)}</p>" for t in section.text]
        body += [_table_html(t) for t in section.tables]
        for path, caption in section.images:
            name = _copy_asset(Path(path), assets, used)
            body.append(
                f'<figure><img src="assets/{name}" alt="{html.escape(caption)}">'
                f"<figcaption>{html.escape(caption)}</figcaption></figure>"
            )
        for path, caption in section.videos:
            name = _copy_asset(Path(path), assets, used)
            body.append(
                f'<figure><video src="assets/{name}" controls muted loop width="384"></video>'
                f"<figcaption>{html.escape(caption)}</figcaption></figure>"
            )
        body += [f"<pre>{html.escape(c)}</pre>" for c in section.code]
    page = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style><script>{_SCRIPT}</script></head>\n"
        "<body>\n" + "\n".join(body) + "\n</body></html>\n"
    )
    index = folder / "index.html"
    from narrated.atomic import atomic_path

    with atomic_path(index) as tmp:  # a kill never leaves half a page under the real name
        tmp.write_text(page, encoding="utf-8")
    return index


def _copy_asset(path: Path, assets: Path, used: set[str]) -> str:
    if not path.is_file():
        raise FileNotFoundError(f"report asset {path} does not exist")
    name = path.name
    stem, suffix, k = path.stem, path.suffix, 1
    while name in used:
        k += 1
        name = f"{stem}_{k}{suffix}"
    used.add(name)
    if path.resolve() != (assets / name).resolve():
        shutil.copyfile(path, assets / name)
    return name


def _table_html(table: Table) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in table.header)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(c))}</td>" for c in row) + "</tr>" for row in table.rows)
    caption = f"<caption>{html.escape(table.caption)}</caption>" if table.caption else ""
    return f"<table>{caption}<thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>"


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)
