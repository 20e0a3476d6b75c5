"""The reference decoder above the animation: FAP frames of a talk or stream → pictures
(:mod:`~mpeg4fa.decoder.renderer`), opening any supported file as frames + head + speech
(:mod:`~mpeg4fa.decoder.source`), single stills from a FAP description
(:mod:`~mpeg4fa.decoder.still`) and MP4 output (:mod:`~mpeg4fa.decoder.video`)."""

__all__: list[str] = []
