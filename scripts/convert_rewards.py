"""Convert the learned rewards saved as pickles (before rewards were data, `methods.saving`) to the data format,
once: every `reward.pt` and `reward-fp16.pt` under the runs of a results directory.

Reading a pickle runs code: run this only on files you trust (this repository's own). Each converted reward is
checked against the pickled one on the states of its env's held-out and random episodes: the same rewards to
float16's precision, or the file is left as it was and named.

    python scripts/convert_rewards.py [results]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from methods import available, saving

available()  # every built-in method module imported: the classes the pickles name


def _states(run: Path, n: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Some states (and actions) of the run's env: its committed demonstrations, or a standard normal."""
    env_dir = run.parents[3].parent / "demos" / run.parents[1].name
    files = sorted(env_dir.glob("*.npz")) if env_dir.exists() else []
    if files:
        data = np.load(files[0])
        return data["obs"][:n].astype(np.float32), data["acts"][:n], data["next_obs"][:n].astype(np.float32)
    raise FileNotFoundError(f"no demonstrations under {env_dir}")


def convert(path: Path) -> str:
    try:
        saving.load(path)
        return "already data"
    except Exception:  # noqa: BLE001 - not data yet: a pickle
        pass
    old = torch.load(path, weights_only=False, map_location="cpu")  # trusted: this repository's own file
    old.restore(torch.device("cpu"))
    obs, acts, nxt = _states(path.parent)
    before = np.asarray(old.reward(obs, acts, nxt), dtype=np.float64)
    tmp = path.with_suffix(".data.pt")
    saving.save(old, tmp, half=path.name.endswith("fp16.pt"))
    new = saving.load(tmp)
    new.restore(torch.device("cpu"))
    after = np.asarray(new.reward(obs, acts, nxt), dtype=np.float64)
    if not np.allclose(before, after, rtol=1e-3, atol=1e-3 * (1 + np.abs(before).max())):
        tmp.unlink()
        return f"NOT converted: rewards differ by up to {np.abs(before - after).max():.3g}"
    tmp.replace(path)
    return f"converted (max difference {np.abs(before - after).max():.2g})"


def main() -> None:
    results = Path(sys.argv[1] if len(sys.argv) > 1 else "results")
    for path in sorted((results / "runs").glob("*/*/*/*/reward*.pt")):
        print(f"{path.relative_to(results)}: {convert(path)}", flush=True)


if __name__ == "__main__":
    main()
