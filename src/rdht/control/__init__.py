"""Control: tuning (5)-(7), the compiled kernel, the runtime controller, loop analysis.

The controller, its file and the tuning functions are reachable from here; they are imported
on first use, so importing a submodule (``rdht.control.tuning``) does not load the others.
"""

__all__ = [
    "DiscretePid",
    "KbPid",
    "ParallelPid",
    "TorqueController",
    "save_controller",
    "target_model",
    "tune",
    "tune_discrete",
]


def __getattr__(name: str):
    """A public name, imported from its module on first use."""
    if name == "TorqueController":
        from rdht.control import controller as home
    elif name == "save_controller":
        from rdht.control import ctlfile as home
    elif name in __all__:
        from rdht.control import tuning as home
    else:
        raise AttributeError(f"module 'rdht.control' has no attribute {name!r}")
    return getattr(home, name)
