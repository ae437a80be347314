"""rdht: torque control of rolling-diaphragm hydrostatic transmissions (Bolignari et al., RA-L 2021).

The top-level names are loaded on first use, so ``import rdht.ident.fit`` (say) does not pull
in the compiled controller and numba.
"""

from __future__ import annotations

import importlib

from rdht._version import __version__ as __version__

# name -> module that defines it
_EXPORTS = {
    "TorqueController": "rdht.control.controller",
    "PlantModel": "rdht.model.plant",
    "DiscretePlant": "rdht.model.plant",
    **{
        name: "rdht.control.tuning"
        for name in (
            "DiscretePid",
            "KbPid",
            "ParallelPid",
            "discretize_pid",
            "kb_from_parallel",
            "parallel_from_kb",
            "target_model",
            "tune",
            "tune_discrete",
        )
    },
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'rdht' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
