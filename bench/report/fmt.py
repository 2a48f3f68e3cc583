"""How the report prints numbers, cells and figures. Shared by every section; imports no section."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.run.record import RunRecord


def cell(recs: list[RunRecord], score=lambda r: r.eval.mean) -> str:
    return cell_of([score(r) for r in recs], [r.eval.n_episodes for r in recs])


def cell_of(seed_means, episodes) -> str:
    """"mean ± std (n=seeds×episodes)" of the seeds' mean returns (std over seeds, ddof 0)."""
    means = np.asarray(list(seed_means), dtype=float)
    if not len(means):
        return "–"
    eps = "/".join(str(e) for e in sorted({int(e) for e in episodes}))
    if len(means) == 1:  # a spread over one seed is undefined, not zero
        return f"{means[0]:.2f} (n=1×{eps})"
    return f"{means.mean():.2f} ± {means.std():.2f} (n={len(means)}×{eps})"


def with_ci(point_low_high: np.ndarray, seeds: int) -> str:
    point, low, high = point_low_high
    return f"{point:.2f} [{low:.2f}, {high:.2f}]" if seeds > 1 else f"{point:.2f} [–]"


def fmt(x) -> str:
    return f"{x:.2f}" if isinstance(x, int | float) else "–"


def fmt_significant(x) -> str:
    """Three significant figures, for values that two decimals would print as 0.00 (a collapsed reward's ~1e-3)."""
    return f"{x:.3g}" if isinstance(x, int | float) else "–"


FIGDIR = "{FIGDIR}"


def img(path: Path, figures: Path, alt: str) -> str:
    """A Markdown image; `write_report` makes the folder relative to REPORT.md."""
    return f"![{alt}]({FIGDIR}/{path.name})"


def mean_of(values: list[float | None]) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


PROSE_WIDTH = 118
"""Prose lines of REPORT.md are wrapped to this width (Markdown joins them): no paragraph is one long line."""


def wrapped(text: str) -> str:
    """`text` with every prose line longer than `PROSE_WIDTH` wrapped; table rows, headings, images, HTML and
    code are left as they are (wrapping would break them). A list item's continuation lines are indented."""
    import textwrap

    out = []
    fenced = False
    for line in text.split("\n"):
        if line.startswith("```"):
            fenced = not fenced
        if fenced or len(line) <= PROSE_WIDTH or line.lstrip().startswith(("|", "#", "![", "<")):
            out.append(line)
            continue
        lead = len(line) - len(line.lstrip())
        bullet = line.lstrip().startswith(("- ", "* ", "> "))
        indent = " " * lead + ("  " if bullet else "")
        if line.lstrip().startswith("> "):
            indent = " " * lead + "> "
        out.append(textwrap.fill(line, PROSE_WIDTH, subsequent_indent=indent, break_long_words=False,
                                 break_on_hyphens=False))
    return "\n".join(out)


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    import re

    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


FINDING_LINES = 3
"""A Findings bullet fits in this many wrapped lines."""


def fits(bullet: str, depth: int = 1) -> bool:
    """Whether a Findings bullet (at list `depth`) wraps, as `wrapped` wraps it, to at most `FINDING_LINES` lines."""
    return len(wrapped("  " * depth + "- " + bullet).split("\n")) <= FINDING_LINES


TEMPLATES = Path(__file__).parent / "templates"
"""The report's fixed texts, one markdown file each, wrapped for reading (a file is one paragraph)."""


def template(name: str, **values) -> str:
    """The fixed text `TEMPLATES/<name>.md` as one line, its placeholders filled with `values` (str.format)."""
    text = " ".join((TEMPLATES / f"{name}.md").read_text().split("\n")).strip()
    return text.format(**values)
