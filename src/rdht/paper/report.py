"""report.md, and report.html rendered from it by a markdown library (markdown-it-py), with the
figures embedded so the page is self-contained."""

from __future__ import annotations

import base64
import html
import os

from markdown_it import MarkdownIt

HEADER = (
    "| quantity | paper | twin | tolerance | verdict | reason of the tolerance |",
    "| --- | --- | --- | --- | --- | --- |",
)


def fmt(v) -> str:
    """A value as the report prints it: four significant digits, yes/no, n/a for NaN, - for none."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v != v:
            return "n/a"
        return f"{v:.4g}"
    if v is None:
        return "-"
    return str(v)


def cell(v) -> str:
    """A table cell: pipes escaped so they do not split the cell."""
    return fmt(v).replace("|", "\\|")


def _quantity(v) -> str:
    c = v.comparison
    return c.quantity + (f" ({c.unit})" if c.unit else "")


def _row(v, verdict=True) -> str:
    cols = [_quantity(v), v.paper_text, fmt(v.reproduced), v.tolerance]
    if verdict:
        cols.append("pass" if v.passed else "**differs**")
    cols.append(v.comparison.reason)
    return "| " + " | ".join(cell(x) for x in cols) + " |"


def markdown(title: str, intro: list[str], sections, verdicts, extra=()) -> str:
    """The report: the summary of every difference first, then one section per experiment with
    its figures, its comparisons and the notes that explain them."""
    lines = [f"# {title}", ""]
    for p in intro:
        lines += [p, ""]
    differs = [v for v in verdicts if not v.passed]
    lines += [f"## Where the twin differs from the paper ({len(differs)} of {len(verdicts)})", ""]
    if differs:
        from rdht.paper.comparisons import NO_CAUSE

        lines += [
            "| section | quantity | paper | twin | tolerance | reason of the tolerance | cause |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for v in differs:
            cause = getattr(v, "cause", "") or NO_CAUSE
            lines.append(f"| {cell(v.comparison.section)} " + _row(v, verdict=False) + f" {cell(cause)} |")
        lines += ["", "The sections below give the measurements behind each.", ""]
    else:
        lines += ["None: every comparison falls within its tolerance.", ""]
    for sec in sections:
        lines += _section(sec, verdicts)
    if extra:
        lines += ["## Beyond the paper", ""]
        for sec in extra:
            lines += _section(sec, verdicts, level=3)
    return "\n".join(lines) + "\n"


def _alt(text: str) -> str:
    """Alt text: the caption without markdown's brackets and emphasis."""
    return text.replace("[", "(").replace("]", ")").replace("*", "").replace("\n", " ")


def _section(sec, verdicts, level=2) -> list[str]:
    lines = [f"{'#' * level} {sec.title}", ""]
    captions = tuple(getattr(sec, "captions", ()))
    for i, fig in enumerate(sec.figures):
        cap = captions[i] if i < len(captions) else ""
        alt = cap or (sec.title if len(sec.figures) == 1 else f"{sec.title}, figure {i + 1}")
        lines += [f"![{_alt(alt)}]({fig})", ""]
        if cap:
            lines += [f"*Figure: {cap}*", ""]
    rows = list(getattr(sec, "verdicts", ())) or [v for v in verdicts if v.comparison.section == sec.key]
    if rows:
        lines += list(HEADER)
        lines += [_row(v) for v in rows]
        lines.append("")
    for note in sec.notes:
        lines += [note, ""]
    for sub in getattr(sec, "subsections", ()):
        lines += _section(sub, verdicts, level=level + 1)
    return lines


CSS = (
    "body{font-family:sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;line-height:1.4}"
    "table{border-collapse:collapse;margin:1em 0;font-size:90%}td,th{border:1px solid #bbb;padding:3px 7px;"
    "vertical-align:top}th{background:#eee}td strong{color:#b00}img{max-width:100%}"
)


def html_page(title: str, md: str, out_dir: str) -> str:
    """``md`` rendered to a self-contained page: each figure it names in ``out_dir`` embedded."""
    mdi = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = mdi.parse(md)
    for tok in tokens:
        for child in tok.children or []:
            if child.type == "image":
                src = child.attrGet("src")
                path = os.path.join(out_dir, str(src))
                if os.path.isfile(path):
                    with open(path, "rb") as fh:
                        child.attrSet("src", "data:image/png;base64," + base64.b64encode(fh.read()).decode("ascii"))
    body = mdi.renderer.render(tokens, mdi.options, {})
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{CSS}</style></head><body>\n{body}</body></html>\n"
    )
