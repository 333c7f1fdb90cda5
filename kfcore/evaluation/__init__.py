"""Evaluation against ground truth (TUM trajectories, RMSE per region, kidnaps) and the HTML report."""

from kfcore.evaluation.evaluate import (  # noqa: F401
    Trajectory, read_tum, write_tum, yaw_to_quaternion,
    quaternion_to_yaw, associate, Evaluation, RegionStats,
    evaluate, evaluate_files, read_frames_csv, region_lookup,
)
from kfcore.evaluation.report import (  # noqa: F401
    MethodResult, write_report, comparison_table,
)

__all__ = [
    "Trajectory", "read_tum", "write_tum", "yaw_to_quaternion", "quaternion_to_yaw",
    "associate", "Evaluation", "RegionStats", "evaluate", "evaluate_files",
    "read_frames_csv", "region_lookup", "MethodResult", "write_report", "comparison_table",
]
