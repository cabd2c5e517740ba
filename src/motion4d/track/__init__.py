"""Sparse and dense point tracking: corners, KLT, descriptor matching and particle video.

`METHODS` (a `motion4d._registry.Registry`) maps each tracking method name to a
factory (``METHODS[name].function(**options)``) that builds a streaming tracker
(``update(frame)`` per frame, then ``tracks()``); `track_video` runs one over a whole
sequence. The first entry is the default.
"""

from motion4d.io.hopkins import from_hopkins, load_hopkins, save_hopkins, to_hopkins
from motion4d.io.tracks import complete_tracks, load_tracks, save_tracks
from motion4d.track.corners import (
    CORNER_METHODS,
    detect_corners,
    harris_response,
    min_eigenvalue_response,
    non_max_suppression,
    refine_corners,
    structure_tensor,
)
from motion4d.track.klt import STATUS_NAMES, KLTParams, KLTTracker, track_klt
from motion4d.track.matching import (
    DESCRIPTOR_METHODS,
    VERIFY_MODELS,
    DescriptorTracker,
    Features,
    MatchResult,
    detect_features,
    match_descriptors,
    match_features,
    track_descriptors,
)
from motion4d.track.methods import METHODS, track_video
from motion4d.track.overlay import draw_tracks, track_colors, write_overlay
from motion4d.track.particles import ParticleParams, ParticleTracker, track_particles

__all__ = [
    "CORNER_METHODS",
    "DESCRIPTOR_METHODS",
    "METHODS",
    "STATUS_NAMES",
    "VERIFY_MODELS",
    "DescriptorTracker",
    "Features",
    "KLTParams",
    "KLTTracker",
    "MatchResult",
    "ParticleParams",
    "ParticleTracker",
    "complete_tracks",
    "detect_corners",
    "detect_features",
    "draw_tracks",
    "from_hopkins",
    "harris_response",
    "load_hopkins",
    "load_tracks",
    "match_descriptors",
    "match_features",
    "min_eigenvalue_response",
    "non_max_suppression",
    "refine_corners",
    "save_hopkins",
    "save_tracks",
    "structure_tensor",
    "to_hopkins",
    "track_colors",
    "track_descriptors",
    "track_klt",
    "track_particles",
    "track_video",
    "write_overlay",
]
