"""``OUTDIR/index.html`` of ``skelframe batch``: one self-contained page.

Every asset's preview thumbnail (its ``preview.png`` downscaled with Pillow, inlined as a
``data:`` URI), its status and figures, in a table sorted by clicking a column header and
filtered by status, with a few lines of vanilla JavaScript and no external resource.
"""
from __future__ import annotations

import base64
import html
import io
from pathlib import Path

__all__ = ["thumbnail", "index_html", "THUMB_SIZE"]

#: the longest side of a thumbnail, in pixels
THUMB_SIZE = 240


def thumbnail(png: str | Path, size: int = THUMB_SIZE) -> str | None:
    """A ``data:image/png;base64,...`` URI of ``png`` scaled to fit ``size`` pixels; None when
    there is no such picture (another ``--export``) or it cannot be read."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(png) as im:
            im.load()
            im = im.convert("RGBA") if im.mode not in ("RGB", "RGBA") else im.copy()
    except (OSError, UnidentifiedImageError, ValueError):
        return None
    im.thumbnail((size, size), Image.Resampling.LANCZOS)
    buf = io.BytesIO()
    im.save(buf, format="PNG", optimize=True)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


_CSS = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.3em; margin: 0 0 .3em; }
p.summary { margin: 0 0 1em; }
table { border-collapse: collapse; }
th, td { border-bottom: 1px solid #ddd; padding: 4px 8px; text-align: left; vertical-align: middle; }
th { background: #f3f3f3; cursor: pointer; user-select: none; white-space: nowrap; }
th[aria-sort=ascending]::after { content: " \\25B2"; }
th[aria-sort=descending]::after { content: " \\25BC"; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.thumb { width: 160px; }
td.thumb img { max-width: 160px; max-height: 120px; display: block; }
td.err { max-width: 40em; color: #a00; font-size: .9em; }
.ok { color: #080; } .error { color: #c00; } .timeout { color: #b60; }
label { margin-right: 1em; }
"""

_JS = """
(function () {
  var table = document.getElementById('assets');
  var body = table.tBodies[0];
  var heads = table.tHead.rows[0].cells;
  function key(row, i, num) {
    var v = row.cells[i].getAttribute('data-v');
    if (num) { var x = parseFloat(v); return isNaN(x) ? -Infinity : x; }
    return (v || '').toLowerCase();
  }
  Array.prototype.forEach.call(heads, function (th, i) {
    th.addEventListener('click', function () {
      var num = th.getAttribute('data-type') === 'num';
      var asc = th.getAttribute('aria-sort') !== 'ascending';
      Array.prototype.forEach.call(heads, function (h) { h.removeAttribute('aria-sort'); });
      th.setAttribute('aria-sort', asc ? 'ascending' : 'descending');
      var rows = Array.prototype.slice.call(body.rows);
      rows.sort(function (a, b) {
        var x = key(a, i, num), y = key(b, i, num);
        return (x < y ? -1 : x > y ? 1 : 0) * (asc ? 1 : -1);
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
  var select = document.getElementById('status-filter');
  select.addEventListener('change', function () {
    Array.prototype.forEach.call(body.rows, function (r) {
      r.hidden = select.value !== 'all' && r.getAttribute('data-status') !== select.value;
    });
  });
})();
"""

#: (header, row key or None, numeric, css class)
_COLUMNS = (
    ("preview", None, False, "thumb"),
    ("asset", "asset", False, ""),
    ("status", "status", False, ""),
    ("template", "template", False, ""),
    ("joints", "joints", True, "num"),
    ("total s", "total", True, "num"),
    ("wall s", "wall_seconds", True, "num"),
    ("peak MB", "peak_rss_mb", True, "num"),
    ("error", "error", False, "err"),
)


def _fmt(v, digits: int = 2) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def index_html(rows: list[dict], thumbs: dict[str, str | None], title: str = "") -> str:
    """The page: ``rows`` as written to ``results.jsonl``, ``thumbs`` from :func:`thumbnail`
    by asset name."""
    esc = html.escape
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    columns = _COLUMNS
    head = "".join(f'<th scope="col"{" data-type=num" if num else ""}>{esc(name)}</th>'
                   for name, _, num, _ in columns)
    body = []
    for r in rows:
        cells = []
        for name, key, num, cls in columns:
            attr = f' class="{cls}"' if cls else ""
            if name == "preview":
                uri = thumbs.get(r["asset"])
                inner = f'<img src="{uri}" alt="{esc(r["asset"])}">' if uri else ""
                cells.append(f'<td{attr} data-v="">{inner}</td>')
                continue
            value = (r.get("timings") or {}).get("total") if key == "total" else r.get(key)
            text = _fmt(value, 1 if key == "peak_rss_mb" else 2)
            if name == "asset" and r["status"] == "ok":
                inner = f'<a href="{esc(r["asset"], quote=True)}/">{esc(text)}</a>'
            elif name == "status":
                inner = f'<span class="{esc(r["status"])}">{esc(text)}'
                inner += " (unchanged)</span>" if r.get("resumed") else "</span>"
            else:
                inner = esc(text)
            cells.append(f'<td{attr} data-v="{esc("" if value is None else str(value), quote=True)}">{inner}</td>')
        body.append(f'<tr data-status="{esc(r["status"], quote=True)}">{"".join(cells)}</tr>')
    summary = ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) or "no asset"
    options = "".join(f'<option value="{esc(s, quote=True)}">{esc(s)} ({n})</option>'
                      for s, n in sorted(counts.items()))
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<title>skelframe batch: {esc(title)}</title>\n"
        "<link rel=\"icon\" href=\"data:,\">\n"
        f"<style>{_CSS}</style>\n</head>\n<body>\n"
        f"<h1>skelframe batch: {esc(title)}</h1>\n"
        f"<p class=\"summary\">{len(rows)} assets: {esc(summary)}. Click a column header to sort. "
        f"<label>status <select id=\"status-filter\"><option value=\"all\">all</option>{options}"
        f"</select></label></p>\n"
        f"<table id=\"assets\">\n<thead><tr>{head}</tr></thead>\n<tbody>\n"
        + "\n".join(body) +
        f"\n</tbody>\n</table>\n<script>{_JS}</script>\n</body>\n</html>\n"
    )
