"""One colour and line style per method, the same in every figure of the report: the reference rows black and grey,
then every installed method in report order (a third-party method too) along a 20-colour palette; controls and
reference rows dashed."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from bench.report.records import method_info, ordered


@dataclass(frozen=True)
class Style:
    color: tuple[float, float, float]
    linestyle: str


@cache
def _palette() -> dict[str, Style]:
    import seaborn as sns

    from methods import available

    # the reference rows in black (expert) and grey (random), dashed: apart from every method's colour
    out = {"expert": Style((0.0, 0.0, 0.0), "--"), "random": Style((0.55, 0.55, 0.55), "--")}
    names = ordered(m for m in available() if m not in out)
    colors = sns.color_palette("tab20", 20)
    for k, name in enumerate(names):
        info = method_info(name)
        # Past 20 methods colours repeat, so the line style changes with each round of the palette.
        dashed = info is not None and info.control is not None
        style = "--" if dashed else ("-", "-.", ":")[(k // 20) % 3]
        out[name] = Style(tuple(colors[k % 20]), style)
    return out


def style(method: str) -> Style:
    """A method's colour and line style; a name no installed method has gets grey."""
    return _palette().get(method, Style((0.3, 0.3, 0.3), ":"))
