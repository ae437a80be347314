"""Code generation for deployment: C99 (:mod:`rdht.export.c`) and IEC 61131-3 Structured Text
(:mod:`rdht.export.st`), both generated from the one description of the difference equations
in :mod:`rdht.control.equations` (through :mod:`rdht.codegen`), with the exact coefficients of a
designed controller; and
the C as an FMI co-simulation FMU (:mod:`rdht.export.fmu`)."""

__all__ = ["TARGETS", "c", "fmu", "st"]

#: the export targets, as ``rdht export --target`` names them
TARGETS = ("c", "st", "fmu")
