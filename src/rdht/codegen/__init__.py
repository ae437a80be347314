"""Source code from the one description of the controller's difference equations.

:mod:`rdht.control.equations` holds the IR (layout, procedures, expression and statement
nodes); :mod:`rdht.codegen.emitter` walks it once for every target, and each back end
(:mod:`~rdht.codegen.python`, :mod:`~rdht.codegen.c`, :mod:`~rdht.codegen.st`) supplies only
its syntax. The files around the generated bodies (headers, function blocks, the FMU) are
written by :mod:`rdht.export`.
"""

__all__ = ["c", "emitter", "python", "st"]
