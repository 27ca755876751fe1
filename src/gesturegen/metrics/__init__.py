"""Evaluation metrics as pure functions on numpy arrays (definitions: peers-and-metrics.md §3).

Accumulating features or clips over a test set is the caller's job (``commands/evaluate.py``).
"""

from gesturegen.metrics.beat import (
    BEAT_VARIANTS,
    EMAGE_JOINTS,
    HA2G_ANGLE_JOINTS,
    BeatNormalisers,
    BeatScore,
    BeatVariant,
    audio_onsets,
    beat_consistency,
    beat_normalisers,
    bone_angle_change,
    clip_beat_consistency,
    dataset_mean_angle_change,
    get_variant,
    merge_beat_normalisers,
    motion_beats,
    pooled_beat_consistency,
)
from gesturegen.metrics.control import control_scores, per_group_control
from gesturegen.metrics.diversity import diversity, diversity_spread, l1div, take_diversity
from gesturegen.metrics.frechet import (
    fgd,
    fgd_bootstrap,
    frechet_distance,
    frechet_from_stats,
    gaussian_stats,
    trace_sqrt_product,
)
from gesturegen.metrics.joins import (
    JoinKinematics,
    join_kinematics,
    pooled_rest_reversion,
    rest_distance,
    rest_reversion_distances,
    span_jerks,
    step_speeds,
)
from gesturegen.metrics.kinematics import (
    bone_length_error,
    dataset_mean_speed,
    jerk,
    joint_speed,
    mean_speed,
    velocity_at_joins,
)
from gesturegen.metrics.maje import maje, mean_joint_position_error

__all__ = [
    "BeatNormalisers",
    "beat_normalisers",
    "merge_beat_normalisers",
    "fgd_bootstrap",
    "JoinKinematics",
    "join_kinematics",
    "pooled_rest_reversion",
    "rest_distance",
    "rest_reversion_distances",
    "span_jerks",
    "step_speeds",
    "BEAT_VARIANTS",
    "EMAGE_JOINTS",
    "HA2G_ANGLE_JOINTS",
    "BeatScore",
    "BeatVariant",
    "audio_onsets",
    "beat_consistency",
    "bone_angle_change",
    "bone_length_error",
    "clip_beat_consistency",
    "control_scores",
    "dataset_mean_angle_change",
    "dataset_mean_speed",
    "diversity",
    "diversity_spread",
    "take_diversity",
    "fgd",
    "frechet_distance",
    "frechet_from_stats",
    "gaussian_stats",
    "get_variant",
    "jerk",
    "joint_speed",
    "l1div",
    "maje",
    "mean_joint_position_error",
    "mean_speed",
    "motion_beats",
    "per_group_control",
    "pooled_beat_consistency",
    "trace_sqrt_product",
    "velocity_at_joins",
]
