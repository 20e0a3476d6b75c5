"""Motion capture (paper Section 3 and Section 4.2): C3D input/output, marker sets, global
head-motion estimation and compensation, rotation-pivot estimation, adjustment to a head
model and conversion to FAPs."""

__all__: list[str] = []
