"""FAP-driven facial animation of a 2½-D head model (paper Sections 2 and 4.2).

``FaceAnimator(head).meshes(frame)`` gives the :class:`mpeg4fa.render.TexturedMesh` list to
draw for one :class:`mpeg4fa.fap.sequence.FapFrame`; ``default_camera(head)`` the suggested
view.
"""

from mpeg4fa.animation.animator import FaceAnimator, default_camera
from mpeg4fa.errors import AnimationError

__all__ = ["AnimationError", "FaceAnimator", "default_camera"]
