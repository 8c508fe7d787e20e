"""The ground-truth grasps of every object a set of worlds holds, packed once on the device.

One object owns them for everyone who needs them: GraspSR and the grasp-call diagnosis
(``envs/gamma_env.py``), the ``oracle`` grasp predictor (``perception/oracle.py``) and the scripted
oracle policy (``eval/oracle_policy.py``).

Layout: the grasps of all object types one after the other, types in sorted name order; type ``t``
owns rows ``type_start[t] .. type_start[t + 1] - 1``; world ``w``'s object slot ``k`` holds type
``slot_type[w, k]``. Poses are in the object's body frame.
"""

from __future__ import annotations

import numpy as np
import torch
import warp as wp

__all__ = ["GroundTruthGrasps"]


class GroundTruthGrasps:
    """Ground-truth grasps of every object type in ``slot_objects``, as Warp arrays.

    Args:
        slot_objects: Per world, the object name of every object slot (``Scene.object_names``).
        ground_truth: Per object name, arrays ``position`` (G, 3) [m], ``quat_xyzw`` (G, 4), ``width``
            (G,) [m] and ``score`` (G,) in the object frame.
        device: Warp device.

    Attributes:
        names: the object types, sorted; type index = position in this list.
        position: (G_total,) vec3 [m]; quat: (G_total,) quat (xyzw); width: (G_total,) [m];
        score: (G_total,); type_start: (T + 1,) int32 row offsets; slot_type: (N, K) int32.
    """

    def __init__(self, slot_objects, ground_truth: dict[str, dict[str, np.ndarray]], device: str):
        names = sorted({name for slots in slot_objects for name in slots})
        missing = [n for n in names if n not in ground_truth]
        if missing:
            raise ValueError(f"no ground-truth grasps for {missing}; run `python tools/annotate_grasps.py`")
        starts = [0]
        for name in names:
            starts.append(starts[-1] + len(ground_truth[name]["score"]))

        def cat(key: str, dim: int) -> np.ndarray:
            return np.concatenate([np.asarray(ground_truth[n][key], dtype=np.float32).reshape(-1, dim) for n in names])

        index = {n: i for i, n in enumerate(names)}
        self.names = names
        self.device = device
        self.position = wp.array(cat("position", 3), dtype=wp.vec3, device=device)
        self.quat = wp.array(cat("quat_xyzw", 4), dtype=wp.quat, device=device)
        self.width = wp.array(cat("width", 1).ravel(), dtype=wp.float32, device=device)
        self.score = wp.array(cat("score", 1).ravel(), dtype=wp.float32, device=device)
        self.type_start = wp.array(np.asarray(starts, dtype=np.int32), dtype=wp.int32, device=device)
        self.slot_type = wp.array(np.array([[index[n] for n in slots] for slots in slot_objects], dtype=np.int32),
                                  dtype=wp.int32, device=device)

    @classmethod
    def for_env(cls, env, gripper: str) -> GroundTruthGrasps:
        """The shipped ground truth of the gripper ``gripper`` (``robot.gripper_name``) for every object
        slot of ``env``."""
        from gamma_newton.perception.grasp_annotation import load_ground_truth_grasps

        slots = [scene.object_names for scene in env.world.scenes]
        names = sorted({n for row in slots for n in row})
        return cls(slots, {n: load_ground_truth_grasps(n, gripper) for n in names}, env.device)

    @property
    def num_grasps(self) -> int:
        return self.position.shape[0]

    def torch_views(self) -> dict[str, torch.Tensor]:
        """Zero-copy torch views: ``position`` (G, 3), ``quat_xyzw`` (G, 4), ``type_start`` (T + 1,)
        int32, ``slot_type`` (N, K) int32."""
        return {"position": wp.to_torch(self.position), "quat_xyzw": wp.to_torch(self.quat),
                "type_start": wp.to_torch(self.type_start), "slot_type": wp.to_torch(self.slot_type)}
