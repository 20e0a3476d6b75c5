"""The DCT face coder of the FBA stream (``coding_type`` 1, docs/formats/fap-dct.md):
transform, segment model, Huffman tables, segment syntax and the coder."""

__all__: list[str] = []
