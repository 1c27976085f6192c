"""Contact onsets seen from samples (LAMMPS has no per-step onset counter to read back).

The native kernel counts every onset at the step it happens; here the touching pairs
(and grain-floor contacts) of consecutive samples are compared, so a contact that starts
and ends between two samples (dem.sample_every steps apart) is missed and the collision
rates are a lower bound. Same code for the library and the standalone mode.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..base import GrainState


class OnsetCounter:
    def __init__(self, width_m: float, bed_depth_m: float):
        self.width, self.depth = float(width_m), float(bed_depth_m)
        self.pairs: set | None = None
        self.floor: np.ndarray | None = None

    def touching(self, st: GrainState) -> tuple[np.ndarray, np.ndarray]:
        """(pairs (k, 2) with i < j, contact-point heights from the bed surface, m)."""
        x = np.mod(st.x_m, self.width)
        top = float(np.max(st.y_m)) + 1.0
        pts = np.column_stack([x, st.y_m])
        tree = cKDTree(pts, boxsize=[self.width, 4.0 * top])
        r = 0.5 * st.diameter_m
        cand = tree.query_pairs(float(2.0 * r.max()), output_type="ndarray")
        if cand.size == 0:
            return np.zeros((0, 2), dtype=int), np.zeros(0)
        i, j = cand[:, 0], cand[:, 1]
        dx = x[i] - x[j]
        dx -= self.width * np.round(dx / self.width)
        dy = st.y_m[i] - st.y_m[j]
        dist = np.hypot(dx, dy)
        keep = dist < r[i] + r[j]
        i, j, dy, dist = i[keep], j[keep], dy[keep], dist[keep]
        # contact point: on the line of centres, in the middle of the overlap
        yc = st.y_m[j] + dy / dist * (r[j] - 0.5 * (r[i] + r[j] - dist))
        return np.column_stack([i, j]), yc - self.depth

    def update(self, st: GrainState) -> tuple[np.ndarray, int]:
        """Onsets since the previous sample: (contact heights, number of floor onsets).
        The first call only records the contacts."""
        pairs, heights = self.touching(st)
        now = {(int(a), int(b)) for a, b in pairs}
        floor = st.y_m < 0.5 * st.diameter_m
        if self.pairs is None:
            new_h, nfloor = np.zeros(0), 0
        else:
            mask = np.array([(int(a), int(b)) not in self.pairs for a, b in pairs], dtype=bool)
            new_h = heights[mask] if mask.size else np.zeros(0)
            nfloor = int(np.sum(floor & ~self.floor))
        self.pairs, self.floor = now, floor
        return new_h, nfloor
