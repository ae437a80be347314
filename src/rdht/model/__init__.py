"""The plant: model (2), its exact sampling, its file, and the paper's constants.

The model and plant-file names are reachable from here, imported on first use.
"""

__all__ = ["DiscretePlant", "MeasuredFRF", "PlantFile", "PlantModel", "load_plant"]


def __getattr__(name: str):
    """A public name, imported from its module on first use."""
    if name in ("DiscretePlant", "PlantModel"):
        from rdht.model import plant as home
    elif name in __all__:
        from rdht.model import plantfile as home
    else:
        raise AttributeError(f"module 'rdht.model' has no attribute {name!r}")
    return getattr(home, name)
