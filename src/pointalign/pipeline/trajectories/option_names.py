"""The options only trajectories take, by name: one list for the CLI's checks and help and for batch rows.
No imports: the CLI reads it before any use case loads."""

TRAJECTORY_OPTIONS = (
    "t_max_diff",
    "t_offset",
    "association",
    "align_first",
    "align_origin",
    "ape_part",
    "rpe_delta",
    "rpe_unit",
    "max_rpe",
)
