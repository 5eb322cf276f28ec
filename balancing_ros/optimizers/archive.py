"""An archive of every non-dominated feasible design a run has evaluated (objectives minimised)."""

from __future__ import annotations

import numpy as np

_PAIRS_PER_CHUNK = 2_000_000  # (candidate, member) pairs compared at once


def archive_memory(members: int, batch: int, n_variables: int, n_objectives: int) -> dict[str, int]:
    """Bytes of an archive of up to ``members`` designs fed batches of ``batch``: the archive
    and its merged copy, a batch's candidates, and one chunk of pairwise comparisons."""
    row = (n_variables + n_objectives) * 8
    return {
        "archive": members * row * 3,
        "archive merge": batch * row * 4 + _PAIRS_PER_CHUNK * n_objectives * 3,
    }


class ParetoArchive:
    """Non-dominated feasible designs: x (p, n_variables), objectives (p, k).

    ``add`` merges a batch; designs with a positive or non-finite violation or non-finite
    objectives are ignored, and a design whose objectives equal an archived one's is not added.
    """

    def __init__(self, n_variables: int, n_objectives: int) -> None:
        self.x = np.empty((0, n_variables))
        self.objectives = np.empty((0, n_objectives))

    def __len__(self) -> int:
        return len(self.x)

    def add(self, designs: np.ndarray, objectives: np.ndarray, violation: np.ndarray) -> None:
        """Merge designs (n, n_variables) with objectives (n, k) and violations (n,)."""
        keep = (violation <= 0.0) & np.isfinite(objectives).all(axis=1)
        x, f = designs[keep], objectives[keep]
        if len(f) == 0:
            return
        from pymoo.util.nds.non_dominated_sorting import find_non_dominated  # when used

        _, first = np.unique(f, axis=0, return_index=True)
        first.sort()
        front = first[np.sort(find_non_dominated(f[first]))]
        x, f = x[front], f[front]
        archived = self.objectives
        step = max(1, _PAIRS_PER_CHUNK // max(1, len(archived)))
        covered = np.zeros(len(f), dtype=bool)  # weakly dominated by an archived design
        dominated = np.zeros(len(archived), dtype=bool)  # archived, dominated by a new design
        for start in range(0, len(f), step):
            new = f[start : start + step, None, :]
            covered[start : start + step] = (archived[None] <= new).all(axis=2).any(axis=1)
            beaten = (new <= archived[None]).all(axis=2) & (new < archived[None]).any(axis=2)
            dominated |= beaten.any(axis=0)
        self.x = np.vstack([self.x[~dominated], x[~covered]])
        self.objectives = np.vstack([archived[~dominated], f[~covered]])
