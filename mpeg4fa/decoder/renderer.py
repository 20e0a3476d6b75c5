"""The reference decoder: FAP frames → pictures of a head, through the animation and the
rasteriser, at one frame size with one camera and background."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

import numpy as np

from mpeg4fa.fap.keyframe_file import KeyFrameFile
from mpeg4fa.fap.sequence import FapFrame, FapSequence
from mpeg4fa.fap.tables import NUM_FAPS
from mpeg4fa.fdp.head_model import HeadModel
from mpeg4fa.render.camera import Camera
from mpeg4fa.render.composite import Background, make_background
from mpeg4fa.render.rasterizer import RenderCache, render

__all__ = ["DEFAULT_SIZE", "FaceRenderer", "held_frames"]

#: Frame size of the conformance golden frames and the CLI default, px.
DEFAULT_SIZE = 256


class FaceRenderer:
    """Renders frames of ``head`` at ``size × size`` px (``width``/``height`` override).

    ``camera`` defaults to the animation's suggested front view
    (:func:`mpeg4fa.animation.default_camera`); ``background`` is anything
    :func:`mpeg4fa.render.make_background` accepts (default neutral grey).
    """

    def __init__(self, head: HeadModel, size: int = DEFAULT_SIZE, *,
                 width: int | None = None, height: int | None = None,
                 camera: Camera | None = None, background: Background = None,
                 keyframes: KeyFrameFile | None = None) -> None:
        from mpeg4fa.animation import FaceAnimator, default_camera

        self.head = head
        self.width = int(width or size)
        self.height = int(height or size)
        self.animator = FaceAnimator(head, keyframes)
        self.camera = camera if camera is not None else default_camera(head)
        self.background = make_background(background, self.width, self.height)
        # the image plane (with split_plane: its unmoving part even while the head turns) is
        # the same frame after frame, so it is composited from recorded fragments; room for
        # every mesh of a frame (plane parts, interior, mask, accessories) and the next ones
        self.cache = RenderCache(capacity=8)

    def frame(self, frame: FapFrame | None = None, values: np.ndarray | None = None
              ) -> np.ndarray:
        """The ``(height, width, 3)`` uint8 picture of one FAP frame (or 68 FAPU values;
        ``None`` for the neutral face)."""
        meshes = self.animator.meshes(frame, values, split_plane=True)
        return render(meshes, self.camera, self.width, self.height, self.background,
                      cache=self.cache)

    def frames(self, seq: FapSequence | Iterable[FapFrame],
               progress: Callable[[int], None] | None = None) -> Iterator[np.ndarray]:
        """Pictures of every frame of ``seq`` in order, FAPs held (:func:`held_frames`);
        ``progress(i)`` is called after frame ``i``."""
        for i, frame in enumerate(held_frames(seq)):
            yield self.frame(frame)
            if progress is not None:
                progress(i)


def held_frames(frames: Iterable[FapFrame]) -> Iterator[FapFrame]:
    """The frames as the face shows them: a FAP not transmitted in a frame keeps the value it
    last had (FAP 1/2 likewise); before its first transmission it is 0 (neutral).

    Our choice — the facts (§3.3 of mpeg4-fba-facts.md, fap_mask_type 01) recall but do not
    confirm that the standard holds FAPs this way; docs/conformance.md, render section.
    """
    values = np.zeros(NUM_FAPS, dtype=np.float64)
    mask = np.zeros(NUM_FAPS, dtype=bool)
    viseme = expression = None
    for frame in frames:
        values = np.where(frame.mask, np.asarray(frame.values, dtype=np.float64), values)
        mask = mask | frame.mask
        viseme = frame.viseme if frame.mask[0] else viseme
        expression = frame.expression if frame.mask[1] else expression
        yield FapFrame(values.copy(), mask.copy(), viseme, expression, frame.frame_number)
