"""Applications built on motion4d's motion estimates: compression, metadata, retrieval."""

from motion4d.apps.compress import (
    CODEC_VERSION,
    PREDICTIONS,
    CompressionResult,
    FrameStats,
    block_motion,
    compress_video,
    decompress_video,
    motion_compensate,
    read_codec_header,
)

__all__ = [
    "CODEC_VERSION",
    "PREDICTIONS",
    "CompressionResult",
    "FrameStats",
    "block_motion",
    "compress_video",
    "decompress_video",
    "motion_compensate",
    "read_codec_header",
]
