"""Evaluation against ground truth (association by timestamp, RMSE per region, share localized, wrong-room frames, kidnap recovery) and the HTML report with its figures.

Layer: the top of the engine (above mapping and io); the CLI and the notebooks use it."""

from kfcore.evaluation.evaluate import (  # noqa: F401
    associate, Evaluation, RegionStats, evaluate,
    evaluate_files, read_frames_csv, region_lookup,
)
from kfcore.evaluation.report import (  # noqa: F401
    MethodResult, write_report, comparison_table, comparison_text,
    error_colour_limit,
)

from kfcore.evaluation.places import (  # noqa: F401
    RoomRecognition, keyframe_regions_from_frames, place_regions, room_recognition,
)

__all__ = [
    "RoomRecognition", "keyframe_regions_from_frames", "place_regions", "room_recognition",
    "associate", "Evaluation", "RegionStats", "evaluate", "evaluate_files",
    "read_frames_csv", "region_lookup", "MethodResult", "write_report", "comparison_table",
    "comparison_text", "error_colour_limit",
]
