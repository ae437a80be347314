"""Beyond the paper, on the twin: the fastest target predicted from the open-loop chirp against
the twin's own stability onset, and the filtered Smith predictor against the paper's design in
the same runs. Split by role as :mod:`rdht.paper` is for the paper itself: the runs
(:mod:`.experiments`), their figures (:mod:`.figures`), the comparisons (:mod:`.comparisons`),
the words (:mod:`.text`) and the report section that puts them together (:mod:`.report`)."""

from rdht.paper.beyond.comparisons import SIDE_BY_SIDE, Row
from rdht.paper.beyond.experiments import (
    HF_CUT_HZ,
    HF_FLOOR_NM,
    HF_JUMP,
    STRUCTURES,
    W_T_HZ,
    ZETA_T,
    Identified,
    Runs,
    TwinSweep,
    backdrive_comparison,
    disturbance_comparison,
    disturbance_run,
    identify_twin,
    plant_mode_residual,
    posture_comparison,
    robustness_table,
    run_all,
    setpoint_comparison,
    twin_sweep,
)
from rdht.paper.beyond.figures import disturbance_figure, posture_figure, robust_figure, sweep_figure
from rdht.paper.beyond.report import section

__all__ = [
    "HF_CUT_HZ",
    "HF_FLOOR_NM",
    "HF_JUMP",
    "SIDE_BY_SIDE",
    "STRUCTURES",
    "W_T_HZ",
    "ZETA_T",
    "Identified",
    "Row",
    "Runs",
    "TwinSweep",
    "backdrive_comparison",
    "disturbance_comparison",
    "disturbance_figure",
    "disturbance_run",
    "identify_twin",
    "plant_mode_residual",
    "posture_comparison",
    "posture_figure",
    "robust_figure",
    "robustness_table",
    "run_all",
    "section",
    "setpoint_comparison",
    "sweep_figure",
    "twin_sweep",
]
