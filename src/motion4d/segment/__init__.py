"""Motion segmentation: of feature trajectories, and of every pixel of a video.

Trajectories: `segment_tracks` runs any method of the `METHODS` registry (the default,
``"ssc"``, Sparse Subspace Clustering, first: the most accurate here on Hopkins
155 with or without the number of motions given; see `motion4d.segment.ssc`) on
`Tracks` or a 2F x N measurement matrix;
`misclassification_error` scores a result against ground truth with the best
(Hungarian) matching of clusters to groups.

Dense video: `segment_video` runs any method of `VIDEO_METHODS` (default
``"graphcut"``: Potts alpha-expansion over motion, colour and temporal costs) on a
list of frames; `evaluate_masks` scores label maps (IoU with Hungarian matching,
boundary F-measure, labelled fraction).
"""

from motion4d.segment.articulated import Articulation, detect_articulation
from motion4d.segment.dominant import (
    DOMINANT_MODELS,
    DominantMotions,
    dense_assignment,
    dominant_motions,
    photometric_residuals,
)
from motion4d.segment.flow_cluster import flow_features, kmeans_flow, mean_shift_flow
from motion4d.segment.graphcut import (
    ExpansionResult,
    PairwiseWeights,
    alpha_expansion,
    color_data_cost,
    contrast_weights,
    gmm_color_cost,
    grabcut_weights,
    motion_data_cost,
    potts_energy,
    refine_labels,
    temporal_data_cost,
)
from motion4d.segment.lsa import local_subspace_affinity, segment_lsa
from motion4d.segment.mask_metrics import (
    UNLABELLED,
    MaskScores,
    boundary_f_measure,
    evaluate_masks,
    foreground_mask,
    iou,
    iou_matrix,
    labelled_fraction,
    match_layers,
)
from motion4d.segment.metrics import best_match_labels, confusion_matrix, misclassification_error
from motion4d.segment.motion_layers import (
    LAYER_MODELS,
    MotionLayers,
    assign_to_motions,
    fit_affine_flow,
    fit_homography_flow,
    fit_patch_affines,
    motion_layers,
    motion_residuals,
    predicted_flow,
)
from motion4d.segment.ncut import ncut_frames, ncut_value_sparse, spatiotemporal_affinity
from motion4d.segment.ransac import segment_ransac
from motion4d.segment.sprites import SpriteModel, compose_sprites, fit_sprites, layer_transforms
from motion4d.segment.ssc import segment_ssc, ssc_affinity, ssc_coefficients
from motion4d.segment.subspace import (
    SegmentationResult,
    complete_low_rank,
    eigengap_num_clusters,
    estimate_num_motions,
    measurement_matrix,
    ncut_value,
    segment_costeira_kanade,
    segment_kmeans,
    segment_rsim,
    segment_sim,
    spectral_clustering,
)
from motion4d.segment.temporal import match_to_previous, propagate_labels, relabel_video
from motion4d.segment.trajectories import METHODS, SubspaceSegmenter, segment_tracks
from motion4d.segment.video import (
    VIDEO_METHODS,
    VideoSegmentation,
    backward_flow_from_forward,
    estimate_video_flows,
    segment_video,
    select_objects,
)

__all__ = [
    "DOMINANT_MODELS",
    "LAYER_MODELS",
    "METHODS",
    "UNLABELLED",
    "VIDEO_METHODS",
    "Articulation",
    "DominantMotions",
    "ExpansionResult",
    "MaskScores",
    "MotionLayers",
    "PairwiseWeights",
    "SegmentationResult",
    "SpriteModel",
    "SubspaceSegmenter",
    "VideoSegmentation",
    "alpha_expansion",
    "assign_to_motions",
    "backward_flow_from_forward",
    "best_match_labels",
    "boundary_f_measure",
    "color_data_cost",
    "complete_low_rank",
    "compose_sprites",
    "confusion_matrix",
    "contrast_weights",
    "dense_assignment",
    "detect_articulation",
    "dominant_motions",
    "eigengap_num_clusters",
    "estimate_num_motions",
    "estimate_video_flows",
    "evaluate_masks",
    "fit_affine_flow",
    "fit_homography_flow",
    "fit_patch_affines",
    "fit_sprites",
    "flow_features",
    "foreground_mask",
    "gmm_color_cost",
    "grabcut_weights",
    "iou",
    "iou_matrix",
    "kmeans_flow",
    "labelled_fraction",
    "layer_transforms",
    "local_subspace_affinity",
    "match_layers",
    "match_to_previous",
    "mean_shift_flow",
    "measurement_matrix",
    "misclassification_error",
    "motion_data_cost",
    "motion_layers",
    "motion_residuals",
    "ncut_frames",
    "ncut_value",
    "ncut_value_sparse",
    "photometric_residuals",
    "potts_energy",
    "predicted_flow",
    "propagate_labels",
    "refine_labels",
    "relabel_video",
    "segment_costeira_kanade",
    "segment_kmeans",
    "segment_lsa",
    "segment_ransac",
    "segment_rsim",
    "segment_sim",
    "segment_ssc",
    "segment_tracks",
    "segment_video",
    "select_objects",
    "spatiotemporal_affinity",
    "spectral_clustering",
    "ssc_affinity",
    "ssc_coefficients",
    "temporal_data_cost",
]
