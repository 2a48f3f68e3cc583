"""One colour and line style per method, the same in every figure of the report: the reference rows first, then
every installed method in report order (a third-party method too) along a 20-colour palette; controls dashed."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from bench.report.records import REFERENCE_ROWS, method_info, ordered


@dataclass(frozen=True)
class Style:
    color: tuple[float, float, float]
    linestyle: str


@cache
def _palette() -> dict[str, Style]:
    import seaborn as sns

    from methods import available

    names = ordered([*REFERENCE_ROWS, *available()])
    colors = sns.color_palette("tab20", 20)
    out = {}
    for k, name in enumerate(names):
        info = method_info(name)
        # Past 20 methods colours repeat, so the line style changes with each round of the palette.
        dashed = name in REFERENCE_ROWS or (info is not None and info.control is not None)
        style = "--" if dashed else ("-", "-.", ":")[(k // 20) % 3]
        out[name] = Style(tuple(colors[k % 20]), style)
    return out


def style(method: str) -> Style:
    """A method's colour and line style; a name no installed method has gets grey."""
    return _palette().get(method, Style((0.5, 0.5, 0.5), ":"))
