"""`spinsail fmm`: the First Mode Model's modes B0, B1, B2 (paper section 2.2, Table 2).

Normalised frequencies are multiples of the spin rate (f / f_spin, dimensionless).
"""

from __future__ import annotations

import math
from pathlib import Path

import click

from spinsail.core.errors import InputError
from spinsail.pipeline.cli import CheckFailed
from spinsail.pipeline.cli.params import INERTIA_RATIO, NSC, POSITIVE, FiniteFloat, cwd_default, echo_json
from spinsail.pipeline.compare import fmmtables
from spinsail.pipeline.report import figures
from spinsail.sim import fmm as fmm_model  # `fmm` is the command group's name here
from spinsail.sim.config import load_config
from spinsail.sim.mass import mass_properties

# relative to the current folder (--help says so)
DEFAULT_TABLE_DIR = "outputs/tables"
DEFAULT_SWEEP_CSV = "outputs/tables/fmm_sweep.csv"
DEFAULT_SWEEP_PNG = "outputs/figures/fmm_mode_diagram.png"


@click.group(name="fmm")
def fmm() -> None:
    """First Mode Model: out-of-plane modes B0, B1, B2 [f / f_spin] of a spinning sail."""



def _ratios_from_options(config, i2_i1, nsc, i1_ix, i3_i2, exact):
    """(FmmParams, paper-form FmmParams or None, spin rate from config, source description)."""
    explicit = [v is not None for v in (i2_i1, nsc, i1_ix)]
    if config is not None:
        if any(explicit) or i3_i2 is not None:
            raise InputError("fmm: give either --config or --i2-i1/--nsc/--i1-ix, not both")
        craft = load_config(config)
        mp = mass_properties(craft)
        paper = fmm_model.params_from_mass(mp)
        params = fmm_model.params_from_mass(mp, exact=True) if exact else paper
        return params, paper, craft.spin_rate_hz, str(config), mp
    if not all(explicit):
        raise InputError("fmm: give --config, or all three of --i2-i1, --nsc and --i1-ix")
    if exact and i3_i2 is None:
        raise InputError("fmm: --exact with explicit ratios needs --i3-i2 (I3/I2, exact flap inertia ratio)")
    if i3_i2 is not None and not exact:
        raise InputError("fmm: --i3-i2 is used only with --exact")
    paper = fmm_model.FmmParams(i2_i1, nsc, i1_ix)
    params = fmm_model.FmmParams(i2_i1, nsc, i1_ix, i3_i2) if exact else paper
    return params, paper, None, "command line", None


def _params_dict(p: fmm_model.FmmParams) -> dict:
    return {"i2_over_i1": p.i2_over_i1, "nsc": p.nsc, "i1_over_ix": p.i1_over_ix,
            "variant": p.variant, "flap_over_i2": p.flap_ratio}


@fmm.command("modes")
@click.option("--config", type=click.Path(path_type=Path), help="Spacecraft TOML (sim/configs/ikaros.toml); "
              "the ratios come from its mass model and the spin rate from [spin].")
@click.option("--i2-i1", type=FiniteFloat(0.0, 1.0, min_open=True), help="I2/I1 (dimensionless), in (0, 1].")
@click.option("--nsc", type=NSC, help="Nsc = Iz/Ix of the main body (dimensionless), in (0, 2].")
@click.option("--i1-ix", type=INERTIA_RATIO, help="I1/Ix: sail over main-body inertia (dimensionless), > 0.")
@click.option("--spin-hz", type=POSITIVE, help="Spin rate [Hz] for mode frequencies in Hz [default: the config's].")
@click.option("--exact", is_flag=True, help="Exact hinged-line flap inertia I3 = sum m (r - ra)^2 instead of the "
              "paper's I2^2/I1; reports the difference from the paper's form.")
@click.option("--i3-i2", type=FiniteFloat(0.0, 1.0, min_open=True), help="I3/I2 (dimensionless) for --exact with explicit ratios.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON: B0, B1, B2 [f/f_spin], f_hz [Hz], params.")
def modes_cmd(config, i2_i1, nsc, i1_ix, spin_hz, exact, i3_i2, as_json) -> None:
    """B0, B1, B2 [f / f_spin] and, with a spin rate, in Hz. Unstable configurations say so."""
    params, paper, config_spin, source, mp = _ratios_from_options(config, i2_i1, nsc, i1_ix, i3_i2, exact)
    spin = spin_hz if spin_hz is not None else config_spin
    m = fmm_model.modes(params)
    f_hz = fmm_model.mode_frequencies_hz(m, spin) if spin is not None else None
    out = {**{n: m.get(n) for n in m.names}, "stable": m.stable, "unstable_reason": m.reason or None,
           "f_hz": list(f_hz) if f_hz else None,
           "params": {**_params_dict(params), "spin_rate_hz": spin, "source": source}}
    if exact:
        pm = fmm_model.modes(paper)
        out["paper_form"] = {**{n: pm.get(n) for n in pm.names}, "stable": pm.stable}
        if m.stable and pm.stable:
            out["exact_minus_paper"] = {k: m[k] - pm[k] for k in m.names}
    if mp is not None:
        out["params"]["inertia_kg_m2"] = {"Ix": mp.ix, "Iz": mp.iz, "I1": mp.i1, "I2": mp.i2, "I3": mp.i3,
                                         "I": mp.i, "J": mp.j}
        out["params"]["ra_m"] = mp.ra_m
    if as_json:
        echo_json(out, indent=2)
        return
    p = params
    click.echo(f"FMM ({p.variant}): I2/I1 = {p.i2_over_i1:.6g}, Nsc = Iz/Ix = {p.nsc:.6g}, "
               f"I1/Ix = {p.i1_over_ix:.6g}" + (f", I3/I2 = {p.flap_ratio:.6g}" if exact else ""))
    if not m.stable:
        click.echo(f"unstable: {m.reason}; no {', '.join(m.names)}")
        return
    for i, name in enumerate(m.names):
        hz = f"  = {f_hz[i]:.6g} Hz at {spin:g} Hz spin" if f_hz else ""
        line = f"{name} = {m[name]:.6g} f_spin{hz}"
        if exact and "exact_minus_paper" in out:
            d = out["exact_minus_paper"][name]
            ref = out["paper_form"][name]
            line += f"   (paper form {ref:.6g}; exact - paper = {d:+.4g}, {100 * d / ref:+.3g} %)"
        click.echo(line)


@fmm.command("table2")
@click.option("--out-dir", type=click.Path(path_type=Path), **cwd_default(DEFAULT_TABLE_DIR),
              help="Folder for table2_fmm.csv and table2_fmm.md.")
@click.option("--json", "as_json", is_flag=True, help="Print the fit and every entry as JSON.")
def table2_cmd(out_dir, as_json) -> None:
    """Fit one (Nsc, I1/Ix) pair to the paper's Table 2; exit 1 if an entry misses its printed digits."""
    fit = fmm_model.fit_table2()
    rows = fmmtables.table2_rows(fit)
    fmmtables.write_table2(fit, out_dir)
    if as_json:
        echo_json({"nsc": fit.nsc, "i1_over_ix": fit.i1_over_ix, "worst_rel_err": fit.worst_rel_err,
                   "all_within_printed_digits": fit.all_within_printed_digits, "entries": rows}, indent=2)
    else:
        click.echo(f"fitted pair: Nsc = Iz/Ix = {fit.nsc:.6g}, I1/Ix = {fit.i1_over_ix:.6g}")
        click.echo(f"{'I2/I1':>6} {'mode':>4} {'printed':>8} {'FMM':>10} {'rel.err':>10}  digits")
        for r in rows:
            click.echo(f"{r['i2_over_i1']:>6g} {r['mode']:>4} {r['printed_over_fspin']:>8} "
                       f"{r['reproduced_over_fspin']:>10.5g} {r['rel_err']:>+10.2e}  "
                       f"{'ok' if r['within_printed_digits'] else 'MISS'}")
        click.echo(f"worst relative error {fit.worst_rel_err:.3g}; wrote {out_dir / 'table2_fmm.csv'}, "
                   f"{out_dir / 'table2_fmm.md'}")
    if not fit.all_within_printed_digits:
        misses = [f"{r['mode']} at I2/I1 = {r['i2_over_i1']:g}" for r in rows if not r["within_printed_digits"]]
        raise CheckFailed(f"Table 2 not reproduced to its printed digits: {', '.join(misses)}")


def _body_ratios(config, nsc, i1_ix):
    """(Nsc, I1/Ix, where they came from): config, explicit, or the Table 2 fit."""
    if config is not None:
        if nsc is not None or i1_ix is not None:
            raise InputError("fmm: give either --config or --nsc/--i1-ix, not both")
        p = fmm_model.params_from_mass(mass_properties(load_config(config)))
        return p.nsc, p.i1_over_ix, str(config)
    if (nsc is None) != (i1_ix is None):
        raise InputError("fmm: give both --nsc and --i1-ix, or neither (then the Table 2 fit is used)")
    if nsc is not None:
        fmm_model.validate_params(0.5, nsc, i1_ix)
        return nsc, i1_ix, "command line"
    fit = fmm_model.fit_table2()
    return fit.nsc, fit.i1_over_ix, "Table 2 fit"


@fmm.command("sweep")
@click.option("--config", type=click.Path(path_type=Path), help="Take Nsc and I1/Ix from this spacecraft TOML.")
@click.option("--nsc", type=NSC, help="Nsc = Iz/Ix (dimensionless) [default: the Table 2 fit].")
@click.option("--i1-ix", type=INERTIA_RATIO, help="I1/Ix (dimensionless) [default: the Table 2 fit].")
@click.option("--points", type=click.IntRange(3, 100000), default=197, show_default=True,
              help="Number of I2/I1 values, evenly spaced strictly inside (0, 1).")
@click.option("--spin-hz", type=POSITIVE, help="Also give the modes in Hz at this spin rate [Hz].")
@click.option("--csv", "csv_path", type=click.Path(path_type=Path), **cwd_default(DEFAULT_SWEEP_CSV),
              help="CSV to write.")
@click.option("--png", "png_path", type=click.Path(path_type=Path), **cwd_default(DEFAULT_SWEEP_PNG),
              help="Mode diagram PNG to write.")
def sweep_cmd(config, nsc, i1_ix, points, spin_hz, csv_path, png_path) -> None:
    """B0, B1, B2 [f / f_spin] over I2/I1 in (0, 1): a CSV and a mode diagram."""
    nsc, i1_ix, source = _body_ratios(config, nsc, i1_ix)
    if spin_hz is not None and not (math.isfinite(spin_hz) and spin_hz > 0):
        raise InputError(f"--spin-hz: must be > 0 Hz; got {spin_hz!r}")
    rows = fmmtables.mode_sweep(nsc, i1_ix, points, spin_hz)
    fmmtables.write_mode_sweep(rows, csv_path)
    figures.save(figures.mode_diagram(rows, nsc, i1_ix, source, fmm_model.TABLE2_PRINTED), png_path, dpi=120)
    n_unstable = sum(not r["stable"] for r in rows)
    click.echo(f"Nsc = {nsc:.6g}, I1/Ix = {i1_ix:.6g} ({source}): {points} values of I2/I1, "
               f"{n_unstable} unstable; wrote {csv_path}, {png_path}")


def peak_options(command):
    """``--NAME`` and ``--NAME-sigma`` [f / f_spin] for each of the FMM's modes (``--b0``, ``--b0-sigma``, ...)."""
    for name in reversed(fmm_model.MODE_NAMES):
        option = name.lower()
        command = click.option(f"--{option}-sigma", type=POSITIVE, help=f"1-sigma of --{option} [f / f_spin].")(command)
        command = click.option(f"--{option}", type=POSITIVE, help=f"Measured {name} peak [f / f_spin].")(command)
    return command


@fmm.command("invert")
@peak_options
@click.option("--config", type=click.Path(path_type=Path), help="Fix Nsc and I1/Ix from this spacecraft TOML.")
@click.option("--nsc", type=NSC, help="Fix Nsc = Iz/Ix (dimensionless).")
@click.option("--i1-ix", type=INERTIA_RATIO, help="Fix I1/Ix (dimensionless).")
@click.option("--fit-body", is_flag=True, help="Fit Nsc and I1/Ix too (needs all three peaks), or the one of "
              "them not fixed by --nsc / --i1-ix (needs two).")
@click.option("--max-sigma", type=POSITIVE, default=3.0, show_default=True,
              help="Refuse if the best FMM misses a peak by more than this many sigma.")
@click.option("--json", "as_json", is_flag=True, help="Print the estimate as JSON.")
def invert_cmd(config, nsc, i1_ix, fit_body, max_sigma, as_json, **measured) -> None:
    """I2/I1 (and optionally Nsc, I1/Ix) from measured normalised peaks, with 1-sigma uncertainties.

    Body ratios default to the Table 2 fit unless --config, --nsc/--i1-ix or --fit-body.
    Exit 1 if the peaks cannot come from any FMM.
    """
    peaks = {}
    for name in fmm_model.MODE_NAMES:
        v, s = measured[name.lower()], measured[f"{name.lower()}_sigma"]
        if (v is None) != (s is None):
            raise InputError(f"--{name.lower()}: give the peak and its --{name.lower()}-sigma together")
        if v is not None:
            peaks[name] = (v, s)
    if not peaks:
        first = fmm_model.MODE_NAMES[0].lower()
        raise InputError(f"fmm invert: give at least one peak, e.g. --{first} 0.890 --{first}-sigma 0.01")
    if not (math.isfinite(max_sigma) and max_sigma > 0):
        raise InputError(f"--max-sigma: must be > 0; got {max_sigma!r}")
    if fit_body:
        if config is not None:
            raise InputError("fmm invert: --fit-body fits the body ratios; do not also give --config")
        if nsc is not None and i1_ix is not None:
            raise InputError("fmm invert: --fit-body with both --nsc and --i1-ix fixed leaves nothing to fit")
        fixed_nsc, fixed_a = nsc, i1_ix  # one of them may stay fixed
        source = "command line" if (nsc is not None or i1_ix is not None) else "fitted"
    else:
        fixed_nsc, fixed_a, source = _body_ratios(config, nsc, i1_ix)
    try:
        inv = fmm_model.invert(peaks, nsc=fixed_nsc, i1_over_ix=fixed_a, max_sigma=max_sigma)
    except fmm_model.NoFmmFit as exc:
        raise CheckFailed(str(exc)) from None
    p = inv.params
    out = {"i2_over_i1": p.i2_over_i1, "nsc": p.nsc, "i1_over_ix": p.i1_over_ix, "sigma": dict(inv.sigma),
           "fitted": list(inv.fitted), "body_ratios_from": source, "measured": {k: list(v) for k, v in peaks.items()},
           "predicted": dict(inv.predicted), "normalised_residuals": dict(inv.normalised_residuals),
           "chi2": inv.chi2, "dof": inv.dof, "chi2_p_value": _chi2_p(inv.chi2, inv.dof),
           "at_bound": list(inv.at_bound)}
    if as_json:
        echo_json(out, indent=2)
        return
    for k in ("i2_over_i1", "nsc", "i1_over_ix"):
        label = {"i2_over_i1": "I2/I1", "nsc": "Nsc = Iz/Ix", "i1_over_ix": "I1/Ix"}[k]
        if k in inv.sigma:
            bound = " (at its bound)" if k in inv.at_bound else ""
            click.echo(f"{label} = {out[k]:.6g} +- {inv.sigma[k]:.2g}{bound}")
        else:
            click.echo(f"{label} = {out[k]:.6g} (fixed, {source})")
    for k, r in inv.normalised_residuals.items():
        click.echo(f"{k}: measured {peaks[k][0]:.6g} +- {peaks[k][1]:.2g}, FMM {inv.predicted[k]:.6g} "
                   f"({r:+.2f} sigma)")
    pv = out["chi2_p_value"]
    click.echo(f"chi2 = {inv.chi2:.3g} with {inv.dof} degree(s) of freedom"
               + (f" (p = {pv:.3g})" if pv is not None else ""))


def _chi2_p(chi2: float, dof: int) -> float | None:
    """Probability of a chi2 this large or larger by chance; None without degrees of freedom."""
    if dof <= 0:
        return None
    from scipy.stats import chi2 as chi2_dist

    return float(chi2_dist.sf(chi2, dof))
