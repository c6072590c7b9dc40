"""Forward kinematics of many configurations at once (the numpy reference's batched form), for
work that needs every link's pose of a block of ticks, such as the log's ``/tf``.

Same products as :meth:`RobotModel.forward_reference`, with a leading axis over the
configurations: ``M_b = O_b exp(ξ̂_b q_b)`` (Rodrigues through the precomputed basis) for all
bodies and ticks in one product, then one batched matrix product per body down the tree.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from vkctask.types import FloatArray as F64

if TYPE_CHECKING:
    from vkctask.model.robot import RobotModel


def link_poses_batch(model: RobotModel, q: ArrayLike) -> F64:
    """Pose in the root frame of every link for each row of ``q`` (B, nq) → (B, links, 4, 4)
    in ``model.links`` order: :meth:`Kinematics.link_poses` of each configuration.
    """
    qs = np.asarray(q, dtype=float)
    nb = model._nb
    val = (qs[:, model._b_q] * model._b_mult + model._b_off)[:, :, None]  # (B, nb, 1)
    coef = np.sin(val * model._coef_scale + model._coef_phase) + val * model._coef_lin
    m = (coef[:, :, None, :] @ model._basis).reshape(qs.shape[0], nb, 4, 4)
    t = np.empty((qs.shape[0], nb + 1, 4, 4))
    t[:, 0] = np.eye(4)
    for b, p in model._plan:
        if p < 0:
            t[:, b + 1] = m[:, b]
        else:
            np.matmul(t[:, p + 1], m[:, b], out=t[:, b + 1])
    return np.asarray(t[:, model._link_body + 1] @ model._link_offset)
