"""Identification: excitation signals, log files, H1 frequency response, SOPDT fit.

:func:`identify_log` (a log or FRF file to a fit with its verdict) and :func:`plant_file` (that
fit to a self-contained plant.json) are reachable from here; they are imported on first use, so
importing a submodule (``rdht.ident.excitation``, ``rdht.ident.io``) does not load the fit.
"""

__all__ = ["IdentifyResult", "identify_log", "plant_file"]


def __getattr__(name: str):
    """A public name, imported from its module on first use."""
    if name in __all__:
        from rdht.ident import identify

        return getattr(identify, name)
    raise AttributeError(f"module 'rdht.ident' has no attribute {name!r}")
