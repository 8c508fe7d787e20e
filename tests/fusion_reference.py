"""Plain sequential float64 numpy reference of the online grasp fusion (same table layout as the
Warp module, so slots can be compared one by one)."""

from __future__ import annotations

import math

import numpy as np

FLIP_X = np.array([1.0, 0.0, 0.0, 0.0])


def quat_mul(a, b):
    """Hamilton product of xyzw quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def rotation_angle(a, b, symmetric):
    d = abs(float(np.dot(a, b)))
    if symmetric:
        d = max(d, abs(float(np.dot(a, quat_mul(b, FLIP_X)))))
    return 2.0 * math.acos(min(d, 1.0))


def merge_quat(fused, new, w, symmetric):
    rep = new
    if symmetric:
        flipped = quat_mul(new, FLIP_X)
        if abs(np.dot(fused, flipped)) > abs(np.dot(fused, new)):
            rep = flipped
    c = float(np.dot(fused, rep))
    if c < 0:
        rep, c = -rep, -c
    theta = math.acos(min(c, 1.0))
    s = math.sin(theta)
    out = (1 - w) * fused + w * rep if s < 1e-6 else (math.sin((1 - w) * theta) * fused + math.sin(w * theta) * rep) / s
    return out / np.linalg.norm(out)


def voxel_key(p, center, voxel, grid):
    idx = np.floor((p - center) / voxel + grid / 2).astype(np.int64)
    if np.any(idx < 0) or np.any(idx >= grid):
        return -1
    return int((idx[0] * grid + idx[1]) * grid + idx[2])


class FusionReference:
    """One world's fused grasps, updated grasp by grasp exactly as the kernels describe."""

    def __init__(self, center, *, grid=64, voxel=0.03, max_cells=256, per_cell=8, angle_deg=45.0, cluster_factor=1.5,
                 min_count=3, min_observations=1, symmetric=True, fuse=True):
        self.center = np.asarray(center, dtype=np.float64)
        self.grid, self.voxel, self.max_cells, self.per_cell = grid, voxel, max_cells, per_cell
        self.angle = math.radians(angle_deg)
        self.cluster_angle = cluster_factor * self.angle
        self.min_count, self.symmetric, self.fuse = min_count, symmetric, fuse
        self.min_observations = min_observations
        s = max_cells * per_cell
        self.keys = np.full(max_cells, -1, dtype=np.int64)
        self.count = np.zeros(max_cells, dtype=np.int64)
        self.position = np.zeros((s, 3))
        self.quat = np.tile([0.0, 0.0, 0.0, 1.0], (s, 1))
        self.score = np.zeros(s)
        self.observations = np.zeros(s, dtype=np.int64)
        self.valid = np.zeros(s, dtype=np.int64)
        self.num_stored = 0
        self.dropped = {"nonfinite": 0, "outside": 0, "overflow": 0}
        self.merges = 0
        self.repeated_merges = 0

    def _entry(self, key, add):
        """Entry of ``key``; a new key takes the next free entry (entries are handed out in order)."""
        taken = np.flatnonzero(self.keys >= 0)
        hit = taken[self.keys[taken] == key]
        if len(hit):
            return int(hit[0])
        if not add or len(taken) == self.max_cells:
            return -1
        e = len(taken)
        self.keys[e] = key
        self.count[e] = 0
        return e

    def insert(self, positions, quats, scores):
        if not self.fuse:
            self.keys[:] = -1
            self.count[:] = 0
            self.score[:] = 0
            self.valid[:] = 0
            self.num_stored = 0
        k_per = self.per_cell
        for p, q, s in zip(np.asarray(positions, np.float64), np.asarray(quats, np.float64), np.asarray(scores, np.float64)):
            if np.isfinite(s) and s <= 0:
                continue
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q)) and np.isfinite(s)) or np.linalg.norm(q) < 1e-6:
                self.dropped["nonfinite"] += 1
                continue
            q = q / np.linalg.norm(q)
            key = voxel_key(p, self.center, self.voxel, self.grid)
            if key < 0:
                self.dropped["outside"] += 1
                continue
            if not self.fuse:
                if self.num_stored >= len(self.score):
                    self.dropped["overflow"] += 1
                    continue
                i = self.num_stored
                self.position[i], self.quat[i], self.score[i], self.valid[i] = p, q, s, 1
                self.observations[i] = 1
                self.num_stored += 1
                continue
            e = self._entry(key, add=True)
            if e < 0:
                self.dropped["overflow"] += 1
                continue
            base, n = e * k_per, self.count[e]
            angles = [rotation_angle(self.quat[base + k], q, self.symmetric) for k in range(n)]
            cur = int(np.argmin(angles)) if n and min(angles) < self.angle else -1
            if cur < 0:
                if n >= k_per:
                    self.dropped["overflow"] += 1
                    continue
                self.position[base + n], self.quat[base + n], self.score[base + n] = p, q, s
                self.observations[base + n] = 1
                self.valid[base + n] = 0
                self.count[e] = n + 1
                self.num_stored += 1
                continue
            self.merges += 1
            rounds = 0
            seen = 1
            while True:
                sf = self.score[base + cur]
                w = s / (sf + s)
                self.position[base + cur] = (1 - w) * self.position[base + cur] + w * p
                self.quat[base + cur] = merge_quat(self.quat[base + cur], q, w, self.symmetric)
                self.score[base + cur] = sf + s
                self.observations[base + cur] += seen
                n = self.count[e]
                others = [(rotation_angle(self.quat[base + k], self.quat[base + cur], self.symmetric), k)
                          for k in range(n) if k != cur]
                others = [(a, k) for a, k in others if a < self.angle]
                if not others:
                    break
                rounds += 1
                other = min(others)[1]
                p, q, s = self.position[base + cur].copy(), self.quat[base + cur].copy(), self.score[base + cur]
                seen = self.observations[base + cur]
                last = n - 1
                if cur != last:
                    self.position[base + cur] = self.position[base + last]
                    self.quat[base + cur] = self.quat[base + last]
                    self.score[base + cur] = self.score[base + last]
                    self.observations[base + cur] = self.observations[base + last]
                    if other == last:
                        other = cur
                self.score[base + last] = 0.0
                self.valid[base + last] = 0
                self.count[e] = last
                self.num_stored -= 1
                cur = other
            self.repeated_merges += rounds
        if self.fuse:
            self.verify()

    def slots(self):
        """Occupied slot indices."""
        if not self.fuse:
            return list(range(self.num_stored))
        return [e * self.per_cell + k for e in range(self.max_cells) if self.keys[e] >= 0 for k in range(self.count[e])]

    def verify(self):
        """Connected components by breadth-first search; valid = component size >= min_count."""
        slots = self.slots()
        cell_of = {i: int(self.keys[i // self.per_cell]) for i in slots}
        g = self.grid
        ijk = {i: np.array([cell_of[i] // (g * g), (cell_of[i] // g) % g, cell_of[i] % g]) for i in slots}
        label = {}
        for start in slots:
            if start in label:
                continue
            label[start] = start
            frontier, members = [start], [start]
            while frontier:
                a = frontier.pop()
                for b in slots:
                    if b not in label and np.max(np.abs(ijk[a] - ijk[b])) <= 1 and \
                            rotation_angle(self.quat[a], self.quat[b], self.symmetric) < self.cluster_angle:
                        label[b] = start
                        frontier.append(b)
                        members.append(b)
            for m in members:
                self.valid[m] = int(len(members) >= self.min_count and self.observations[m] >= self.min_observations)
        self.valid[[i for i in range(len(self.valid)) if i not in set(slots)]] = 0

    def valid_set(self):
        idx = [i for i in self.slots() if self.valid[i]]
        return self.position[idx], self.quat[idx], self.score[idx]

    def reward_scores(self, mean=False):
        """The valid grasps' scores as r_go and D_gg read them: fused, or per merged prediction."""
        idx = [i for i in self.slots() if self.valid[i]]
        score = self.score[idx].astype(np.float64)
        return score / np.maximum(self.observations[idx], 1) if mean else score

    def gripper_distance(self, p_grip, q_grip, beta_position=0.3, beta_angle=0.2, mean=False):
        pos, quat, _ = self.valid_set()
        score = self.reward_scores(mean)
        if len(score) == 0:
            return math.inf
        return min(math.exp(-s) * (beta_position * np.linalg.norm(p_grip - p) + beta_angle * rotation_angle(q_grip, q, self.symmetric))
                   for p, q, s in zip(pos, quat, score))
