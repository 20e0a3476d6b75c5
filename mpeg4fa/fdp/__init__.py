"""Face definition: the 84 feature points, FAPU, and the head model."""

__all__: list[str] = []
