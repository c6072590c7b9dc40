"""Names vkctask itself adds to a robot, defined once for the spec checks, the model and the log.

With ``robot.planar_base`` the model adds a root link ``world`` and the joints ``base_x``
(prismatic along world x), ``base_y`` (prismatic along world y) and ``base_theta`` (revolute
about z) above the URDF's root link, through the links ``base_x_link`` and ``base_y_link``.
"""

from __future__ import annotations

#: Joints the virtual planar base adds above the URDF root (``robot.planar_base``), in q order.
PLANAR_BASE_JOINTS: tuple[str, str, str] = ("base_x", "base_y", "base_theta")
#: The root link the model adds with ``robot.planar_base``.
WORLD_LINK = "world"
#: The links the planar base adds: the new root, then the child links of ``base_x``, ``base_y``.
PLANAR_BASE_LINKS: tuple[str, str, str] = (WORLD_LINK, "base_x_link", "base_y_link")
#: The frame name of the virtual end-effector F_v in logs (``/tf``, ``/wrench``).
VKC_FRAME = "vkc"
