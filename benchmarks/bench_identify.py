"""Identification speed: ``fit_sopdt`` of a 20 s, 1 kHz chirp log (target <= 0.3 s) and
``rdht identify`` on that log as a fresh process (target <= 1 s), idle and with two busy
background processes. Baselines in the same run: scipy's own H1 ingredients (one welch + one
csd call on the record) for the in-process fit, the same fit with the former expm-based
sampled model (to show what the closed form buys), the same FRF fitted again in one process
(what the content-keyed memo of ``fit_sopdt`` answers, against a fit from scratch), and for the CLI a bare
``python -c "import numpy"`` process and the floor no ``rdht identify`` can beat,
``python -c "import numpy, scipy.optimize, scipy.signal"`` (welch / csd, chirp and
least_squares are scipy's: importing them is most of the command's time); the row "rdht
identify - floor" is what is rdht's own. rdht is byte-compiled first
(:func:`compile_bytecode`), as an installed package is.

Measured (2-core machine, other work beside it; medians, idle / loaded): rdht identify 1.04 /
1.44 s, its floor 0.86 / 1.18 s, so rdht's own share 0.16 / 0.32 s (imports, reading the log,
the FRFs, both fits); fit_sopdt 73 / 106 ms. Before issue 14's last part, in the same
conditions: 1.05 / 1.53 s and 82 / 99 ms.

    python benchmarks/bench_identify.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from _load import Row, check, cpu_load, paired, print_rows
from bench_sampling import expm_discretize
from scipy import signal

from rdht.ident import excitation
from rdht.ident import fit as fit_module
from rdht.ident.fit import fit_sopdt
from rdht.ident.frf import estimate_frf
from rdht.model import plant as plant_module
from rdht.model.plant import DiscretePlant, PlantModel


def _record():
    ex = excitation.chirp(0, 100, 20, 0.5)
    y = PlantModel.from_table1(150).discretize(1e-3).simulate(ex.value)
    y = y + np.random.default_rng(0).normal(size=y.size) * 0.07
    return ex.value, y


class _ExpmDiscretePlant(DiscretePlant):
    """DiscretePlant whose ZOH matrices come from the expm baseline (same class otherwise)."""

    @classmethod
    def _zoh_matrices(cls, plant, dt_s, eps_s):
        return expm_discretize(plant, dt_s, eps_s)


def _expm_coefficients(freq_hz, zeta, delay_s, gain, dt_s):
    """plant.sampled_coefficients from the expm baseline's sampling (what the fit's residual and
    grid search call)."""
    dp = _ExpmDiscretePlant.from_plant(PlantModel(freq_hz, zeta, delay_s, gain), dt_s)
    return plant_module.SampledCoefficients(*dp._coefficients, dp.delay_samples)


#: the imports no ``rdht identify`` can avoid: numpy, and scipy's welch / csd (frf), chirp
#: (excitation) and least_squares (fit)
FLOOR = "import numpy, scipy.optimize, scipy.signal"


def compile_bytecode() -> None:
    """Byte-compile the rdht being measured, as ``pip install`` does. Where
    PYTHONDONTWRITEBYTECODE is set (this machine's sessions set it) a source checkout has no
    .pyc, and every fresh process would compile rdht's modules from source (~60 ms here), a
    cost the installed package never pays (numpy and scipy, installed, are not compiled)."""
    import compileall

    import rdht

    compileall.compile_dir(os.path.dirname(rdht.__file__), quiet=1)


def _cli_series(path, repeat):
    """Wall times (s) of ``rdht identify LOG``, of ``import numpy`` and of the scipy floor,
    interleaved run by run."""
    cli, base, floor = np.empty(repeat), np.empty(repeat), np.empty(repeat)
    for i in range(repeat):
        for out, argv in (
            (base, ["-c", "import numpy"]),
            (floor, ["-c", FLOOR]),
            (cli, ["-m", "rdht", "identify", path]),
        ):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, *argv], check=True, stdout=subprocess.DEVNULL)
            out[i] = time.perf_counter() - t0
    return cli, base, floor


def main(repeat: int = 5, n_load: int = 2) -> list[Row]:
    u, y = _record()
    frf = estimate_frf(u, y, 1000.0, warn=False)

    def h1():
        signal.welch(u, fs=1000, nperseg=y.size)
        signal.csd(u, y, fs=1000, nperseg=y.size)

    # every fit from scratch, as one rdht identify does: the memoised fits, the grid search's
    # responses and the plant samplings (rdht.model.plant), which the package keeps between
    # fits, are forgotten before each
    def fit():
        fit_module.clear_caches()
        plant_module._sampled.cache_clear()
        fit_sopdt(frf)

    def fit_again():  # the same FRF fitted again in one process: the memo's answer
        fit_sopdt(frf)

    def fit_expm():
        fit_module.clear_caches()
        plant_module._sampled.cache_clear()
        saved = fit_module.DiscretePlant, fit_module.sampled_coefficients
        # only where fit.py looks them up
        fit_module.DiscretePlant, fit_module.sampled_coefficients = _ExpmDiscretePlant, _expm_coefficients
        try:
            fit_sopdt(frf)
        finally:
            fit_module.DiscretePlant, fit_module.sampled_coefficients = saved

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "chirp20s.csv")
        t = np.arange(u.size) * 1e-3
        np.savetxt(path, np.column_stack([t, u, y]), delimiter=",", header="t,T_d,T_p", comments="")
        compile_bytecode()
        subprocess.run([sys.executable, "-m", "rdht", "identify", path], check=True, stdout=subprocess.DEVNULL)
        f_i, h_i = paired(fit, h1, repeat)
        a_i, _ = paired(fit_again, fit, repeat)
        e_i, _ = paired(fit_expm, h1, max(2, repeat // 2))
        c_i, cb_i, cf_i = _cli_series(path, repeat)
        with cpu_load(n_load):
            f_l, h_l = paired(fit, h1, repeat)
            a_l, _ = paired(fit_again, fit, repeat)
            e_l, _ = paired(fit_expm, h1, max(2, repeat // 2))
            c_l, cb_l, cf_l = _cli_series(path, repeat)
    return [
        Row("baseline: scipy welch + csd of the record", "ms", h_i, h_l, scale=1e3),
        Row("baseline: fit_sopdt with expm sampling", "ms", e_i, e_l, scale=1e3),
        check(Row("fit_sopdt (20 s log, sampled model)", "ms", f_i, f_l, target="<= 300 ms", scale=1e3), 300),
        Row("fit_sopdt / (welch + csd)", "x", f_i / h_i, f_l / h_l),
        Row("fit_sopdt of the same FRF again (memoised)", "ms", a_i, a_l, scale=1e3),
        Row("baseline: python -c 'import numpy'", "s", cb_i, cb_l),
        Row(f"floor: python -c '{FLOOR}'", "s", cf_i, cf_l),
        check(Row("rdht identify LOG (fresh process, wall)", "s", c_i, c_l, target="<= 1 s"), 1.0),
        Row("rdht identify - floor (what is rdht's)", "s", c_i - cf_i, c_l - cf_l),
        Row("rdht identify / baseline", "x", c_i / cb_i, c_l / cb_l),
    ]


if __name__ == "__main__":
    print_rows("identification", main())
