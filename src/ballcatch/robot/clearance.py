"""The arm's own volume, for the check that a ball on the plate does not touch the arm.

The model file's collision geoms (capsules, cylinders and spheres exactly; anything else by its
bounding sphere), except those that move rigidly with the plate (the plate's body and its
ancestors up to the last joint: the flange under the plate, which the plate shields from a ball
resting on it). The controller side loads
the robot's model file for this, not the plant: the same file its kinematics come from.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from ballcatch.robot.kinematics import Array


@dataclasses.dataclass(frozen=True, eq=False)
class ArmVolume:
    """Segments (``half`` along each geom's z) and radii of the arm's collision geoms.

    Attributes:
        model: the robot's MjModel (the model file alone), data: its MjData.
        geoms: (G,) geom ids; half: (G,) half-lengths, m; radius: (G,) m; flat: (G,) True
            for a cylinder (flat ends), False for a capsule or sphere (round ends).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    geoms: Array
    half: Array
    radius: Array
    flat: Array

    @classmethod
    def from_model_file(cls, path, exclude_body: str = "plate") -> ArmVolume:
        model = mujoco.MjModel.from_xml_path(str(path))
        body = model.body(exclude_body).id
        excluded = {0, body}  # the world's (none in a robot file) and the plate's rigid group
        while model.body_jntnum[body] == 0 and model.body_parentid[body] != 0:
            body = int(model.body_parentid[body])
            excluded.add(body)
        geoms, half, radius, flat = [], [], [], []
        for g in range(model.ngeom):
            if not (model.geom_contype[g] or model.geom_conaffinity[g]):
                continue  # visual only
            if int(model.geom_bodyid[g]) in excluded:
                continue
            kind, size = int(model.geom_type[g]), model.geom_size[g]
            if kind in (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)):
                segment, r = size[1], size[0]
            elif kind == int(mujoco.mjtGeom.mjGEOM_SPHERE):
                segment, r = 0.0, size[0]
            else:
                segment, r = 0.0, model.geom_rbound[g]
            geoms.append(g)
            half.append(float(segment))
            radius.append(float(r))
            flat.append(kind == int(mujoco.mjtGeom.mjGEOM_CYLINDER))
        return cls(model, mujoco.MjData(model), np.array(geoms, dtype=int), np.array(half),
                   np.array(radius), np.array(flat))  # fmt: skip

    def clearance(self, q: Array, points: Array) -> Array:
        """Distance from each point (K, 3) to the arm's surface at its configuration q (K, 6),
        m, (K,); negative inside."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        points = np.atleast_2d(np.asarray(points, dtype=float))
        out = np.empty(len(q))
        for k in range(len(q)):
            self.data.qpos[:] = q[k]
            mujoco.mj_kinematics(self.model, self.data)
            centre = self.data.geom_xpos[self.geoms]
            axis = self.data.geom_xmat[self.geoms].reshape(-1, 3, 3)[:, :, 2]
            offset = points[k] - centre
            axial = np.einsum("gi,gi->g", offset, axis)
            radial = np.linalg.norm(offset - axial[:, None] * axis, axis=1)
            # round ends: distance to the segment less the radius
            along = np.clip(axial, -self.half, self.half)
            rounded = np.hypot(radial, axial - along) - self.radius
            # flat ends: outside the side, the end face, or the rim
            beyond, outside = np.abs(axial) - self.half, radial - self.radius
            flat = np.where(
                (beyond > 0) & (outside > 0), np.hypot(beyond, outside), np.maximum(beyond, outside)
            )
            out[k] = float(np.min(np.where(self.flat, flat, rounded)))
        return out
