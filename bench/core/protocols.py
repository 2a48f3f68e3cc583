"""How episodes end: the protocols a run is made under, each an object that the pipeline and the report ask what
an episode's end means, how runs and files under it are named and whether the controls' bounds apply. A protocol
is one `EpisodeProtocol` in `BY_NAME` (and its name in `ProtocolName`); nothing else branches on its name.

- `paper`: the envs as the paper ran them; an episode ends when the agent fails, so a positive reward pays for
  survival. Its records and files predate the protocol axis and keep their names.
- `fixed`: every scored, demonstrated and diagnosed episode lasts the env's time limit; after a fall the env
  absorbs (`bench.core.envs.FixedHorizon`), so no reward can score by keeping the agent alive or by ending the
  episode, and the controls must hold their acceptance bounds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from bench.core.errors import BenchError

ProtocolName = Literal["paper", "fixed"]


@dataclass(frozen=True)
class EpisodeProtocol:
    name: str
    fixed_horizon: bool
    """Every episode lasts the env's time limit (a fall absorbs); else the env ends episodes as gymnasium does."""
    as_published: bool
    """The envs as the paper ran them: its Table 1 and the survival bias of its protocol are read under this one."""
    names_runs: bool
    """Its name enters run keys, demonstration files and report sections (False: `paper`'s records and files,
    made before the protocol was an axis, keep theirs)."""

    @property
    def bounds_controls(self) -> bool:
        """The controls' acceptance bounds apply: survival pays nothing, so `constant` must stay near random and
        `env-reward` must reach the RL floor."""
        return self.fixed_horizon

    def section(self, budget: str) -> str:
        """The report section (and figure names) of a budget under this protocol: `quick`, `quick-fixed`."""
        return f"{budget}-{self.name}" if self.names_runs else budget

    def collected_as(self, source: str, revision: str | None = None) -> str:
        """A demonstration file's source name under this protocol (with the env's revised semantics, if any)."""
        if not self.names_runs:
            return source
        return f"{source}-{self.name}" + (f"-{revision}" if revision is not None else "")


BY_NAME: dict[str, EpisodeProtocol] = {
    "paper": EpisodeProtocol("paper", fixed_horizon=False, as_published=True, names_runs=False),
    "fixed": EpisodeProtocol("fixed", fixed_horizon=True, as_published=False, names_runs=True),
}
PROTOCOLS: tuple[ProtocolName, ...] = tuple(BY_NAME)  # type: ignore[assignment]


def protocol_of(name: str) -> EpisodeProtocol:
    if name not in BY_NAME:
        raise BenchError(f"unknown protocol '{name}' (choose from {', '.join(BY_NAME)})")
    return BY_NAME[name]
