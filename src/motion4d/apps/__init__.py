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
from motion4d.apps.metadata import (
    MotionInterval,
    SegmentDescription,
    VideoDescription,
    describe_segments,
    find_segments,
)
from motion4d.apps.metadata_io import (
    DESCRIPTION_SCHEMA,
    DESCRIPTION_VERSION,
    read_description,
    validate_description,
    write_description,
)
from motion4d.apps.retrieval import (
    INDEX_VERSION,
    QueryHit,
    VideoIndex,
    build_index,
    load_index,
    query_index,
    save_index,
)

__all__ = [
    "CODEC_VERSION",
    "DESCRIPTION_SCHEMA",
    "DESCRIPTION_VERSION",
    "INDEX_VERSION",
    "PREDICTIONS",
    "CompressionResult",
    "FrameStats",
    "MotionInterval",
    "QueryHit",
    "SegmentDescription",
    "VideoDescription",
    "VideoIndex",
    "block_motion",
    "build_index",
    "compress_video",
    "decompress_video",
    "describe_segments",
    "find_segments",
    "load_index",
    "motion_compensate",
    "query_index",
    "read_codec_header",
    "read_description",
    "save_index",
    "validate_description",
    "write_description",
]
