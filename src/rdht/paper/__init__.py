"""The paper's experiments on the twin: comparisons, figures, report, ``rdht reproduce``
(:func:`rdht.paper.reproduce.run`)."""

__all__ = ["reproduce"]
