"""The results of one run of the paper's experiments on the twin: what the comparisons, the
figures, the CSV files, the notes and metrics.json all read."""

from __future__ import annotations

from dataclasses import dataclass

from rdht.model.plant import PlantModel
from rdht.paper import experiments as X


@dataclass(frozen=True, eq=False)
class Results:
    """Everything one run measured, in the paper's order.

    Parameters
    ----------
    config : rdht.paper.experiments.Config
        What the run did.
    table1 : dict
        Hose length (cm) -> :class:`rdht.paper.experiments.OpenLoopFamily` (fig. 3, Table I).
    gains : tuple
        Per hose length: the gains of (7) from the Table I fit.
    design_plant : PlantModel
        The 150 cm family fitted in the sampled convention: the model the controller is
        designed from.
    static : rdht.twin.checks.StaticChecks
        The clamped twin's static torque accuracy and stiffness.
    delay_budget : rdht.twin.checks.DelayBudget
        Where the 150 cm line's identified delay comes from.
    fig5, settling, fig6, fig7 : experiments results
        The Smith-predictor comparison, the settling study, the target sweeps, the postures.
    fig8, fig9 : dict
        Backdriving runs by (setpoint, frequency) and sine-tracking runs by (amplitude, frequency).
    stage_s : dict
        Experiment name -> wall time (s) it took in this run.
    """

    config: X.Config
    table1: dict
    gains: tuple
    design_plant: PlantModel
    static: object
    delay_budget: object
    fig5: X.SmithComparison
    settling: X.SettlingStudy
    fig6: X.TargetSweeps
    fig7: X.Postures
    fig8: dict
    fig9: dict
    stage_s: dict
