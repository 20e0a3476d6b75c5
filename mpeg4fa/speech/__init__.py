"""Speech: audio loading, speech codecs (G.723.1, Opus) and speech-driven lip sync."""

__all__: list[str] = []
