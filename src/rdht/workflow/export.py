"""A designed controller as deployable code: C99, IEC 61131-3 Structured Text or an FMI
co-simulation FMU, the files of ``rdht export`` in memory and written all or nothing."""

from __future__ import annotations

from rdht._validate import InputError

__all__ = ["EXPORT_TARGETS", "export_controller", "export_files", "load_controller"]

#: what a controller can be exported as
EXPORT_TARGETS = ("c", "st", "fmu")


def load_controller(path, design_only: bool = False):
    """The controller a ctl.json holds (:meth:`rdht.control.controller.TorqueController.load`);
    ``design_only``: without its compiled kernel, enough to export it."""
    from rdht.control.controller import TorqueController

    return TorqueController.load(path, design_only=design_only)


def export_files(ctl, target: str, *, precision: str = "double", fmi: str = "3", name: str = "ctl") -> dict:
    """The files of one export target, ``{file name: text or bytes}``, nothing written.

    Parameters
    ----------
    ctl : rdht.control.controller.TorqueController
        The design (design only is enough: the generators need its coefficients).
    target : str
        "c" (rdht_ctl.h, rdht_ctl.c), "st" (the function block as .st, .TcPOU and its
        coefficients' .TcDUT) or "fmu" (compiled here: ``<name>.fmu``).
    precision : str
        C only: "double" (bit-identical to the kernel) or "float".
    fmi : str
        FMU only: the FMI version, "3" or "2".
    name : str
        FMU only: its model name (``rdht export`` names it after the ctl.json).

    Returns
    -------
    dict
    """
    if target == "c":
        from rdht.export import c

        return c.generate_for(ctl, precision)
    if target == "st":
        from rdht.export import st

        return st.generate_for(ctl)
    if target == "fmu":
        from rdht.export import fmu

        file_name, data = fmu.build(ctl, name, fmi)
        return {file_name: data}
    raise InputError(f"target must be one of {', '.join(EXPORT_TARGETS)}, got {target!r}")


def export_controller(ctl, out_dir, target: str, **options) -> list[str]:
    """Write the files of :func:`export_files` (its ``options``) into the existing folder
    ``out_dir``, all or nothing (:func:`rdht.export.files.write_all`); the paths written."""
    from rdht.export.files import write_all

    return write_all(out_dir, export_files(ctl, target, **options))
