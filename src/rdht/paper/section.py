"""What the report is made of: a :class:`Section` (a heading, its figures with captions, its
comparisons and notes), and the :class:`BeyondContext` every "Beyond the paper" section is
built from. Below both the orchestration (:mod:`rdht.paper.reproduce`) and the modules that
build sections, so each imports it downward."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Section:
    """One section of the report.

    The comparisons of :mod:`rdht.paper.comparisons` whose section is ``key`` are tabled under
    its heading, unless the section brings its own ``verdicts``.

    Parameters
    ----------
    key : str
        Identifier; for an extra section, its key under ``metrics.json["beyond"]``.
    title : str
        The heading.
    figures : tuple of str
        File names of the figures (PNG, in the output folder), shown in order.
    notes : tuple of str
        Paragraphs (markdown) after the figures and the comparison table.
    metrics : dict
        An extra section's numbers, written to ``metrics.json["beyond"][key]``.
    verdicts : tuple
        An extra section's own :class:`rdht.paper.comparisons.Verdict` rows, tabled in the
        section and kept out of the summary of differences from the paper.
    captions : tuple of str
        One per figure: its caption, also its alt text (default: the section's title).
    subsections : tuple of Section
        Sections under this one's heading, one level down (their ``metrics`` are not used).
    """

    key: str
    title: str
    figures: tuple = ()
    notes: tuple = ()
    metrics: dict = field(default_factory=dict)
    verdicts: tuple = ()
    captions: tuple = ()
    subsections: tuple = ()


@dataclass(frozen=True)
class BeyondContext:
    """What a "Beyond the paper" section is built from.

    Parameters
    ----------
    results : rdht.paper.results.Results
        Everything the paper's experiments measured in this run (its design model among them).
    cfg : rdht.paper.experiments.Config
        The run's configuration; ``cfg.bench(name)`` gives a bench with its own noise stream.
    out_dir : str
        The folder the section's figures are written to.
    progress : bool
        Whether to show progress bars.
    """

    results: object
    cfg: object
    out_dir: str
    progress: bool
