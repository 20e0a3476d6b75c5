"""ASF GUIDs (ASF specification 01.20.03 §10, as listed in shared/spec/asf-and-speech-facts.md
§1.2). On disk a GUID is stored in Windows layout: ``uuid.UUID(text).bytes_le``."""

from __future__ import annotations

import uuid

from mpeg4fa.probe import signature

__all__ = ["AUDIO_MEDIA", "AUDIO_SPREAD", "BINARY_MEDIA", "COMMAND_MEDIA", "CONTENT_DESCRIPTION",
           "DATA", "FILE_PROPERTIES", "HEADER", "HEADER_EXTENSION", "MPEG4FA_TALK",
           "NO_ERROR_CORRECTION", "PADDING", "RESERVED_1", "SIMPLE_INDEX",
           "STREAM_BITRATE_PROPERTIES", "STREAM_PROPERTIES", "STREAM_TYPE_NAMES", "VIDEO_MEDIA",
           "guid", "guid_text"]


def guid(text: str) -> bytes:
    """The 16 on-disk bytes of the GUID written as ``text``."""
    return uuid.UUID(text).bytes_le


def guid_text(raw: bytes) -> str:
    """The text form of 16 on-disk GUID bytes."""
    return str(uuid.UUID(bytes_le=bytes(raw))).upper()


#: The Header Object, 75B22630-668E-11CF-A6D9-00AA0062CE6C: the file's signature, written in
#: mpeg4fa.probe (the one format detector).
HEADER = signature("asf")
DATA = guid("75B22636-668E-11CF-A6D9-00AA0062CE6C")
SIMPLE_INDEX = guid("33000890-E5B1-11CF-89F4-00A0C90349CB")
FILE_PROPERTIES = guid("8CABDCA1-A947-11CF-8EE4-00C00C205365")
STREAM_PROPERTIES = guid("B7DC0791-A9B7-11CF-8EE6-00C00C205365")
HEADER_EXTENSION = guid("5FBF03B5-A92E-11CF-8EE3-00C00C205365")
CONTENT_DESCRIPTION = guid("75B22633-668E-11CF-A6D9-00AA0062CE6C")
STREAM_BITRATE_PROPERTIES = guid("7BF875CE-468D-11D1-8D82-006097C9A2B2")
PADDING = guid("1806D474-CADF-4509-A4BA-9AABCB96AAE8")
RESERVED_1 = guid("ABD3D211-A9BA-11CF-8EE6-00C00C205365")

AUDIO_MEDIA = guid("F8699E40-5B4D-11CF-A8FD-00805F5C442B")
VIDEO_MEDIA = guid("BC19EFC0-5B4D-11CF-A8FD-00805F5C442B")
COMMAND_MEDIA = guid("59DACFC0-59E6-11D0-A3AC-00A0C90348F6")
BINARY_MEDIA = guid("3AFB65E2-47EF-40F2-AC2C-70A90D71D343")

NO_ERROR_CORRECTION = guid("20FB5700-5B55-11CF-A8FD-00805F5C442B")
AUDIO_SPREAD = guid("BFC3CD50-618F-11CF-8BB2-00AA00B4E220")

#: Our own header object carrying the talk's stream info and head assets as VRT header
#: packets (docs/formats/asf.md). Our choice: a name-based UUID, so readers that do not
#: know it skip it by its size, as the ASF specification requires.
MPEG4FA_TALK = uuid.uuid5(uuid.NAMESPACE_URL, "urn:mpeg4fa:asf:talk-object").bytes_le

STREAM_TYPE_NAMES: dict[bytes, str] = {
    AUDIO_MEDIA: "audio", VIDEO_MEDIA: "video", COMMAND_MEDIA: "command",
    BINARY_MEDIA: "binary",
}
