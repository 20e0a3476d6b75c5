"""The FBA face bitstream (ISO/IEC 14496-2 §7.12): syntax, the predictive coder with its
arithmetic coder (``coding_type`` 0), the encoder, the decoder, and EPF-driven encoding."""

__all__: list[str] = []
