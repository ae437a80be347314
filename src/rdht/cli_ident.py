"""``rdht identify`` and ``rdht chirp``: identification from logs on the command line."""

from __future__ import annotations

import json
import os

import numpy as np

from .cli import UserError, _finite


def _check_out_path(path: str, exts: tuple[str, ...], flag: str) -> str:
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise UserError(f"{flag} {path}: directory {d} does not exist")
    if not path.lower().endswith(exts):
        raise UserError(f"{flag} {path}: the file name must end in {' or '.join(exts)}")
    return path


def identify_log(path: str, input_col: str, output_col: str, band_hz, *, time_column="t",
                 fs_hz=None, model=None, free_gain=False, segment_s=None):
    """FRF + fit from a log file or an FRF file; returns (frf, fit, fit_continuous, log), the
    last two None for an FRF file."""
    from . import logs
    from .fit import fit_sopdt
    from .frf import estimate_frf

    if logs.is_frf_file(path):
        frf = logs.read_frf(path)
        fit = fit_sopdt(frf, band_hz, model=model or "continuous", free_gain=free_gain)
        return frf, fit, None, None
    log = logs.read_log(path, [input_col, output_col], time_column=time_column, fs_hz=fs_hz)
    logs.check_excitation(log, input_col, band_hz)
    frf = estimate_frf(log[input_col], log[output_col], log.fs_hz, segment_s=segment_s, warn=False)
    fit = fit_sopdt(frf, band_hz, model=model or "sampled", free_gain=free_gain)
    cont = fit_sopdt(frf, band_hz, model="continuous", free_gain=free_gain) if fit.model == "sampled" else None
    return frf, fit, cont, log


def _cmd_identify(args) -> int:
    from .frf import estimate_frf, log_grid
    from . import plots

    band = tuple(args.band)
    if not (0 <= band[0] < band[1]):
        raise UserError(f"--band must be two frequencies LOW HIGH with 0 <= LOW < HIGH, got {band[0]:g} {band[1]:g}")
    if args.plot:
        _check_out_path(args.plot, (".png",), "--plot")
    frf, fit, cont, log = identify_log(args.log, args.input, args.output, band, time_column=args.time_column,
                                  fs_hz=args.fs, model=args.model, free_gain=args.free_gain,
                                  segment_s=args.segment_s)
    low = []
    plot_frf = frf
    if log is not None:
        grid = log_grid(max(band[0], 0.2), min(0.45 * log.fs_hz, 2 * band[1]), 40)
        plot_frf = estimate_frf(log[args.input], log[args.output], log.fs_hz, freq_hz=grid,
                                segment_s=args.segment_s, warn=False)
        low = [(a, b) for a, b in plot_frf.band(*band).low_coherence_bands(0.9)]
    out = fit.as_dict()
    if cont is not None:
        out["continuous_model"] = {"freq_hz": cont.plant.freq_hz, "zeta": cont.plant.zeta,
                                   "delay_ms": cont.plant.delay_s * 1e3,
                                   "delay_ms_std": cont.delay_s_std * 1e3,
                                   "residual_std": cont.residual_std}
    out["low_coherence_bands_hz"] = [list(b) for b in low]
    out["source"] = args.log
    if args.plot:
        plots.save(plots.bode_fit(plot_frf, fit, title=os.path.basename(args.log)), args.plot)
        out["plot"] = args.plot
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    p = fit.plant
    print(f"{args.log}: {fit.n_points} FRF points in {band[0]:g}-{band[1]:g} Hz, model {fit.model}")
    print(f"  w    = {p.freq_hz:.4f} +/- {fit.freq_hz_std:.4f} Hz")
    print(f"  zeta = {p.zeta:.5f} +/- {fit.zeta_std:.5f}")
    print(f"  tau  = {p.delay_s*1e3:.4f} +/- {fit.delay_s_std*1e3:.4f} ms")
    if fit.gain_std > 0:
        print(f"  gain = {p.gain:.4f} +/- {fit.gain_std:.4f}")
    print(f"  std of complex error: {fit.residual_std:.4g}")
    if cont is not None:
        print(f"  continuous model (the paper's convention, includes the hold's half sample): "
              f"w = {cont.plant.freq_hz:.4f} Hz, zeta = {cont.plant.zeta:.5f}, tau = {cont.plant.delay_s*1e3:.4f} ms")
    if low:
        print("  low coherence (< 0.9): " + ", ".join(f"{a:.3g}-{b:.3g} Hz" for a, b in low))
    if args.plot:
        print(f"  plot: {args.plot}")
    return 0


def add_identify(sub) -> None:
    p = sub.add_parser("identify", help="FRF and second-order-plus-delay fit from a log")
    p.add_argument("log", help="log file (.csv with header, .mat, .npz) or FRF file (freq_hz, re, im)")
    p.add_argument("--input", default="T_d", help="input column (default T_d)")
    p.add_argument("--output", default="T_p", help="output column (default T_p)")
    p.add_argument("--band", nargs=2, type=_finite("--band"), default=[1.0, 80.0], metavar=("LOW", "HIGH"),
                   help="fit band in Hz (default 1 80)")
    p.add_argument("--time-column", default="t", help="time column in s (default t)")
    p.add_argument("--fs", type=_finite("--fs"), default=None, help="sample rate in Hz if there is no time column")
    p.add_argument("--model", choices=["sampled", "continuous"], default=None,
                   help="model convention (default: sampled for logs, continuous for FRF files)")
    p.add_argument("--free-gain", action="store_true", help="fit the static gain too")
    p.add_argument("--segment-s", type=_finite("--segment-s"), default=None,
                   help="Welch segment length in s (default: whole record)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", default=None, help="write a Bode plot of data and fit with coherence (.png)")
    p.set_defaults(func=_cmd_identify)


def _cmd_chirp(args) -> int:
    from .excitation import chirp

    _check_out_path(args.out, (".csv",), "--out")
    ex = chirp(args.f0, args.f1, args.duration, args.amplitude, bias=args.bias, fs_hz=args.fs)
    ex.to_csv(args.out, column=args.column)
    print(f"wrote {args.out}: {ex.t_s.size} samples at {args.fs:g} Hz, {args.f0:g}-{args.f1:g} Hz, "
          f"amplitude {args.amplitude:g} Nm, bias {args.bias:g} Nm")
    return 0


def add_chirp_arguments(p) -> None:
    """The linear chirp's flags, shared by ``rdht chirp`` and ``rdht bench chirp``."""
    p.add_argument("--f0", type=_finite("--f0"), default=0.0, help="start frequency, Hz")
    p.add_argument("--f1", type=_finite("--f1"), default=100.0, help="end frequency, Hz")
    p.add_argument("--duration", type=_finite("--duration"), default=20.0, help="s")
    p.add_argument("--amplitude", type=_finite("--amplitude"), default=0.5, help="Nm")
    p.add_argument("--bias", type=_finite("--bias"), default=0.0, help="Nm")


def add_chirp(sub) -> None:
    p = sub.add_parser("chirp", help="write a linear chirp excitation as CSV")
    add_chirp_arguments(p)
    p.add_argument("--fs", type=_finite("--fs"), default=1000.0, help="sample rate, Hz")
    p.add_argument("--column", default="T_d", help="name of the signal column (default T_d)")
    p.add_argument("--out", required=True, help="CSV file to write")
    p.set_defaults(func=_cmd_chirp)
