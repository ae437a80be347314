"""The workflows behind ``rdht identify``, ``rdht robust``, ``rdht tune`` and ``rdht studio``, for
the command line, other front ends and scripts alike: a log identified into a self-contained
plant file, a design certified from the measured FRF that file carries (never from a re-read
log), and the tune report with the one rule that refuses to save an unsafe design.

>>> from rdht import workflow                                       # doctest: +SKIP
>>> found = workflow.identify_plant("log.csv", "T_d", "T_p")         # doctest: +SKIP
>>> found.plant_file.save("plant.json")                              # doctest: +SKIP
>>> cert = workflow.certify_plant(found.plant_file, 0.7071, 1e-3, target_freq_hz=25.0)  # doctest: +SKIP
>>> cert.design("smith").max_target.max_target_freq_hz               # doctest: +SKIP
>>> rep = workflow.tune_report(found.plant_file.sampled_plant(1e-3), 25.0, 0.7071, 1e-3,
...                            plant_file=found.plant_file)           # doctest: +SKIP
"""

from __future__ import annotations

from rdht.workflow.certify import (
    Certification,
    certificate_text,
    certify_design,
    certify_log,
    certify_plant,
    default_structure_options,
    model_robust_maximum,
    options_text,
    save_refusal,
    structure_max_target,
)
from rdht.workflow.export import EXPORT_TARGETS, export_controller, export_files, load_controller
from rdht.workflow.plant import (
    DEFAULT_FIT_BAND_HZ,
    DEFAULT_FRF_BAND_HZ,
    IdentifiedPlant,
    PoorFitError,
    certificate_frf,
    identification_text,
    identify_plant,
)
from rdht.workflow.tune import EQUATIONS, TuneReport, certificate_summary, loop_robustness, tune_report

__all__ = [
    "DEFAULT_FIT_BAND_HZ",
    "DEFAULT_FRF_BAND_HZ",
    "EQUATIONS",
    "EXPORT_TARGETS",
    "Certification",
    "IdentifiedPlant",
    "PoorFitError",
    "TuneReport",
    "certificate_frf",
    "certificate_summary",
    "certificate_text",
    "certify_design",
    "certify_log",
    "certify_plant",
    "default_structure_options",
    "export_controller",
    "export_files",
    "identification_text",
    "identify_plant",
    "load_controller",
    "loop_robustness",
    "model_robust_maximum",
    "options_text",
    "save_refusal",
    "structure_max_target",
    "tune_report",
]
