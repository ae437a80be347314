"""rdht: torque control of rolling-diaphragm hydrostatic transmissions (Bolignari et al., RA-L 2021).

The whole workflow from here, in the order it runs: a log read and identified into a plant file
(``read_log``, ``estimate_frf``, ``fit_sopdt``, ``identify_log``, ``identify_plant``,
``plant_file``, ``load_plant``), the design tuned and certified from the measured FRF
(``tune``, ``tune_report``, ``certify_design``, ``certify_plant``, ``save_refusal``), the
controller saved and loaded (``save_controller``, ``load_controller``) and exported as code
(``export_controller``, ``export_files``).

The top-level names are loaded on first use, so ``import rdht.ident.fit`` (say) does not pull
in the compiled controller and numba.

>>> import rdht                                                              # doctest: +SKIP
>>> found = rdht.identify_plant("log.csv")                                   # doctest: +SKIP
>>> plant = found.plant_file.sampled_plant(1e-3)                             # doctest: +SKIP
>>> rep = rdht.tune_report(plant, 25.0, 0.7071, 1e-3, plant_file=found.plant_file)  # doctest: +SKIP
>>> rdht.save_controller(rep.controller, "ctl.json")                         # doctest: +SKIP
>>> rdht.export_controller(rdht.load_controller("ctl.json"), "out", "c")     # doctest: +SKIP
"""

from __future__ import annotations

import importlib

from rdht._version import __version__ as __version__


def _from(module: str, *names: str) -> dict[str, str]:
    return dict.fromkeys(names, module)


# name -> module that defines it
_EXPORTS = {
    **_from("rdht.control.controller", "TorqueController"),
    **_from("rdht.model.plant", "PlantModel", "DiscretePlant"),
    **_from(
        "rdht.control.tuning",
        "DiscretePid",
        "KbPid",
        "ParallelPid",
        "discretize_pid",
        "kb_from_parallel",
        "parallel_from_kb",
        "target_model",
        "tune",
        "tune_discrete",
    ),
    # identification and plant files
    **_from("rdht.ident.io", "read_log"),
    **_from("rdht.ident.frf", "FrequencyResponse", "estimate_frf"),
    **_from("rdht.ident.fit", "FitResult", "fit_sopdt"),
    **_from("rdht.ident.identify", "IdentifyResult", "identify_log", "plant_file"),
    **_from("rdht.model.plantfile", "PlantFile", "load_plant"),
    # controller files
    **_from("rdht.control.ctlfile", "save_controller"),
    # the workflow: identify, tune, certify, export
    **_from(
        "rdht.workflow",
        "Certification",
        "IdentifiedPlant",
        "PoorFitError",
        "TuneReport",
        "certify_design",
        "certify_log",
        "certify_plant",
        "export_controller",
        "export_files",
        "identify_plant",
        "load_controller",
        "save_refusal",
        "tune_report",
    ),
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    """A top-level name, imported from its module on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'rdht' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names and every lazily loaded one."""
    return sorted(set(globals()) | set(_EXPORTS))
