"""`spinsail mpm`: run the Multi Particle Model and its physical checks."""

from __future__ import annotations

import time
from dataclasses import asdict
from importlib import resources
from pathlib import Path

import click
from tqdm import tqdm

from spinsail.core.errors import InputError
from spinsail.core.tomlfile import read_toml
from spinsail.core.telemetry import read_telemetry
from spinsail.pipeline.analysis import chain, guards
from spinsail.pipeline.checks import mpm_analysis
from spinsail.pipeline.checks import mpm_checks
from spinsail.pipeline.cli import CheckFailed, params
from spinsail.pipeline.cli.params import (DEFAULT_MIN_POSITIVE, NONNEGATIVE, OPEN_FRACTION, POSITIVE, RESOLUTION,
                                          FiniteFloat, echo_json)
from spinsail.sim.config import load_config
from spinsail.sim.fmm import MODE_NAMES
from spinsail.sim.mpm.mesh import build_mesh
from spinsail.sim.mpm.scenario import DEFAULT_SCENARIOS, geometry_from_spacecraft, load_scenario, with_overrides
from spinsail.sim.mpm.integrate import INTEGRATORS
from spinsail.sim.mpm.stage import (RunDiverged, RunInterrupted, check_resources, estimate_without_stepping,
                                    run_scenario)
from spinsail.sim.plume import PlumeParams, cylinder_panels, firing_summary

DEFAULT_CONFIG = Path(str(resources.files("spinsail.sim.configs") / "ikaros.toml"))  # the bundled craft


def scenario_names(path: Path = DEFAULT_SCENARIOS) -> list[str]:
    """The names of the scenarios of a scenario file, in the file's order (for --help: no check of their tables)."""
    try:
        tables = read_toml(path, "scenario").get("scenario")
    except (InputError, OSError):  # the help must show even when the bundled file cannot be read
        return []
    return list(tables) if isinstance(tables, dict) else []


def _scenario_help() -> str:
    names = scenario_names()
    return ("Scenario name in the scenario file" + (f" (the bundled file's: {', '.join(names)})." if names else "."))


@click.group()
def mpm() -> None:
    """Multi Particle Model: mass-spring sail, rigid main body; velocity Verlet or the paper's Runge-Kutta-Gill."""


@mpm.command()
@click.argument("config", type=click.Path(path_type=Path))
@click.option("--scenario", "scenario_name", required=True,
              help=_scenario_help())
@click.option("--scenarios", "scenarios_path", type=click.Path(path_type=Path), default=DEFAULT_SCENARIOS,
              show_default=True, help="Scenario TOML file.")
@click.option("--out", type=click.Path(path_type=Path), required=True,
              help="Canonical telemetry Parquet to write (t [s], wx, wy, wz [rad/s], body frame); "
                   "sidecars RUN.diag.parquet and RUN.snapshots.npz go beside it.")
@click.option("--resolution", type=RESOLUTION, help="Override: radial lines per quarter panel (even).")
@click.option("--duration-s", type=POSITIVE, help="Override: simulated span [s].")
@click.option("--stiffness-scale", type=POSITIVE, help="Override: factor on the membrane's E h [1].")
@click.option("--tether-stiffness-scale", type=POSITIVE,
              help="Override: factor on the tethers' EA [1] (1: the config's EA; independent of --stiffness-scale).")
@click.option("--split-quadrants/--one-membrane", "split_quadrants", default=None,
              help="Override: four separate quarter panels, or one continuous membrane.")
@click.option("--sample-rate-hz", type=FiniteFloat(DEFAULT_MIN_POSITIVE, 100.0), help="Override: telemetry sample rate [Hz].")
@click.option("--integrator", type=click.Choice(INTEGRATORS),
              help="Override: velocity Verlet (verlet, the default) or Runge-Kutta-Gill (rkg, the paper's method).")
@click.option("--no-plume", is_flag=True,
              help="Thruster firings (the scenario's [firing] table) apply the reaction only, no plume.")
@click.option("--resume", is_flag=True, help="Continue from RUN.checkpoint.npz (written on Ctrl-C).")
@click.option("--force", is_flag=True, help="Run even beyond the memory and wall-time limits (docs/errors.md).")
@click.option("--no-progress", is_flag=True, help="No progress bar (for logs).")
@click.option("--json", "as_json", is_flag=True, help="Print the run summary as JSON.")
def run(config, scenario_name, scenarios_path, out, resolution, duration_s, stiffness_scale, tether_stiffness_scale,
        split_quadrants, sample_rate_hz, integrator, no_plume, resume, force, no_progress, as_json) -> None:
    """Integrate SCENARIO for the craft in CONFIG and write canonical telemetry (source = "mpm")."""
    guards.writable_output(out, "--out")  # before the run, not after hours of it
    sc = with_overrides(load_scenario(scenario_name, scenarios_path), resolution=resolution,
                        duration_s=duration_s, stiffness_scale=stiffness_scale,
                        tether_stiffness_scale=tether_stiffness_scale, split_quadrants=split_quadrants,
                        sample_rate_hz=sample_rate_hz, integrator=integrator)
    guards.output_not_input(out, "--out", [config, scenarios_path])
    start_wall = time.perf_counter()
    # The bar starts with the first sample, so that it comes after the run's header lines.
    bars: list[tqdm] = []

    def on_sample(t: float) -> None:
        if not bars:
            bars.append(tqdm(total=sc.duration_s, unit="sim s", disable=no_progress or as_json or params.quiet(),
                             dynamic_ncols=True,
                             bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s sim [{elapsed}<{remaining}, {rate_fmt}]"))
        bars[0].update(t - bars[0].n)

    def close_bar() -> None:
        for bar in bars:
            bar.close()

    try:
        forced = run_scenario(config, sc, scenarios_path, out, plume=not no_plume, force=force, resume=resume,
                              on_sample=on_sample, report=None if as_json else params.LOG.info)
    except RunInterrupted as exc:
        close_bar()
        click.echo(f"spinsail mpm: {exc}", err=True)
        raise SystemExit(130) from None
    except RunDiverged as exc:
        raise CheckFailed(str(exc)) from None
    finally:
        close_bar()
    p = forced.prepared
    wall = time.perf_counter() - start_wall
    summary = {"out": str(out), "scenario": sc.name, "particles": p.model.n_particles, "dt_s": p.dt_s,
               "simulated_s": sc.duration_s, "wall_s": wall}
    if as_json:
        echo_json(summary)
    else:
        params.LOG.info(f"wrote {out} ({sc.duration_s:g} s simulated in {wall:.1f} s wall)")


def _print(results: list[mpm_checks.CheckResult], as_json: bool) -> None:
    if as_json:
        echo_json([asdict(r) for r in results])
        return
    width = max(len(r.name) for r in results)
    click.echo(f"{'check':<{width}}  {'value':>10}  {'bar':>8}  result  detail")
    for r in results:
        click.echo(f"{r.name:<{width}}  {r.value:10.3g}  {r.bar:8.1g}  {'PASS' if r.passed else 'FAIL':6}  "
                   f"{r.detail} [{r.unit}]")


@mpm.command()
@click.option("--config", type=click.Path(path_type=Path), default=DEFAULT_CONFIG, show_default=True,
              help="Spacecraft TOML.")
@click.option("--scenarios", "scenarios_path", type=click.Path(path_type=Path), default=DEFAULT_SCENARIOS,
              show_default=True, help="Scenario TOML file.")
@click.option("--convergence", is_flag=True,
              help="Also run the stiffness convergence sweep of free_oscillation (minutes).")
@click.option("--scales", default="0.01,0.03,0.1", show_default=True,
              help="Stiffness scales [1] of the convergence sweep, comma separated.")
@click.option("--sweep-resolution", type=RESOLUTION, default=8, show_default=True,
              help="Mesh resolution of the convergence sweep (radial lines per quarter).")
@click.option("--run", "run_path", type=click.Path(path_type=Path),
              help="A deployment run's telemetry: check its B0 against the FMM's.")
@click.option("--refined", "refined_path", type=click.Path(path_type=Path),
              help="The same deployment on a finer mesh: check B0 moves < 1 %.")
@click.option("--settle-s", type=NONNEGATIVE, default=500.0, show_default=True,
              help="Deployment spectra start this long after release [s].")
@click.option("--continuous/--no-continuous", default=True, show_default=True,
              help="Run free_oscillation_continuous (one membrane) at each --continuous-tethers scale and check "
                   "its B0 and B1 against the prestressed FMM to 1 % (about 4 minutes).")
@click.option("--continuous-tethers", default="0.01,1.0", show_default=True,
              help="Tether EA scales [1] of the continuous-membrane runs, comma separated.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def check(config, scenarios_path, convergence, scales, sweep_resolution, run_path, refined_path, settle_s,
          continuous, continuous_tethers, as_json) -> None:
    """Run the MPM's physical checks and print them; exit 1 if any fails."""
    sweep_scales = _scales(scales, "--scales")
    tether_scales = _scales(continuous_tethers, "--continuous-tethers")
    craft = load_config(config)
    geom = geometry_from_spacecraft(craft)
    spin = craft.spin_rate_hz
    results = [mpm_checks.check_kernel_agreement(geom, spin)]
    results += mpm_checks.check_conservation(geom, spin)
    results.append(mpm_checks.check_rigid_nutation(geom, load_scenario("rigid_check", scenarios_path), spin))
    if convergence:
        sc = with_overrides(load_scenario("free_oscillation", scenarios_path), resolution=sweep_resolution)
        results += mpm_checks.check_stiffness_convergence(mpm_checks.stiffness_sweep(geom, sc, spin, sweep_scales))
    if continuous:
        base = load_scenario("free_oscillation_continuous", scenarios_path)
        for ts in tether_scales:
            pred, measured, _ = mpm_checks.continuous_membrane_run(
                geom, with_overrides(base, tether_stiffness_scale=ts), spin)
            results += mpm_checks.check_continuous_membrane(pred, measured, f"tethers_{ts:g}")
    if run_path is not None:
        fmm = mpm_checks.fmm_of_config(craft)
        b0 = {}
        for label, path in (("default", run_path), ("refined", refined_path)):
            if path is None:
                continue
            frame, _ = read_telemetry(path)
            b0[label], f_spin = mpm_checks.deployment_b0(frame["t"].to_numpy(), frame["wx"].to_numpy(),
                                                      frame["wz"].to_numpy(), fmm["paper"][0], settle_s)
        res = mpm_checks.check_deployment(b0["default"], fmm["paper"][0])
        results.append(mpm_checks.CheckResult(res.name, res.value, res.bar, res.unit, res.passed,
                                              res.detail + f"; exact hinged-line FMM B0 {fmm['exact'][0]:.4f}"))
        if "refined" in b0:
            results.append(mpm_checks.check_refinement(b0["default"], b0["refined"]))
    _print(results, as_json)
    failed = [r.name for r in results if not r.passed]
    if failed:
        raise CheckFailed(", ".join(failed))


@mpm.command()
@click.argument("config", type=click.Path(path_type=Path))
@click.option("--thrusters", "thruster_ids", default="3,4", show_default=True,
              help="Ids of the thrusters firing together, comma separated (reorientation: 1,2 or 3,4).")
@click.option("--scenario", "scenario_name", default="reorientation", show_default=True,
              help="Scenario whose sail mesh (resolution, quarter panels) is used, flat and undeformed.")
@click.option("--scenarios", "scenarios_path", type=click.Path(path_type=Path), default=DEFAULT_SCENARIOS,
              show_default=True, help="Scenario TOML file.")
@click.option("--resolution", type=RESOLUTION, help="Override: radial lines per quarter panel (even).")
@click.option("--no-plume", is_flag=True, help="Reaction only (plume rows zero).")
@click.option("--force", is_flag=True, help="Build the mesh even beyond the memory limit (docs/errors.md).")
@click.option("--json", "as_json", is_flag=True,
              help="Print the summary as JSON: one record per source, force [N] and torque [N m].")
def firing(config, thruster_ids, scenario_name, scenarios_path, resolution, no_plume, force, as_json) -> None:
    """Force and torque of one firing about the centre of mass: reaction, plume on body, plume on sail.

    Body frame, the sail flat and undeformed (the scenario's mesh); force [N], torque [N m].
    """
    craft = load_config(config)
    try:
        ids = [int(v) for v in thruster_ids.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"--thrusters: expected comma-separated integer ids; got {thruster_ids!r}") from None
    if not ids:
        raise InputError("--thrusters: name at least one thruster id")
    thrusters = [craft.thruster(i) for i in ids]
    params = None if no_plume else _plume_params(craft)
    sc = with_overrides(load_scenario(scenario_name, scenarios_path), resolution=resolution)
    geometry = geometry_from_spacecraft(craft)
    check_resources(estimate_without_stepping(sc, geometry), sc, force)
    mesh = build_mesh(geometry, sc.resolution, split_quadrants=sc.split_quadrants, hub_grading=sc.hub_grading)
    com = (mesh.mass[:, None] * mesh.x0).sum(axis=0) / (mesh.mass.sum() + mesh.body_mass_kg)
    panels = cylinder_panels(craft.body.radius_m, craft.body.height_m)
    frame = firing_summary(thrusters, mesh.x0, mesh.triangles, panels, com, params or _any_params(),
                           body_radius_m=craft.body.radius_m, body_height_m=craft.body.height_m,
                           plume=params is not None)
    if as_json:
        echo_json({"thrusters": ids, "plume": params is not None, "frame": "body",
                   "units": {"force": "N", "torque": "N m"},
                   "centre_of_mass_m": [float(v) for v in com],
                   "rows": [{"source": k, **{c: float(v) for c, v in row.items()}} for k, row in frame.iterrows()]})
        return
    click.echo(f"firing of thrusters {','.join(map(str, ids))} ({', '.join(f'{t.thrust_n:g} N' for t in thrusters)}), "
               f"plume {'off' if params is None else 'on'}; sail mesh {mesh.x0.shape[0]} particles, flat; "
               f"about the centre of mass, body frame")
    click.echo(f"{'source':<14} {'Fx [N]':>11} {'Fy [N]':>11} {'Fz [N]':>11} "
               f"{'Tx [N m]':>11} {'Ty [N m]':>11} {'Tz [N m]':>11}")
    for name, row in frame.iterrows():
        click.echo(f"{name:<14} " + " ".join(f"{v:11.4g}" for v in row.to_numpy()))


def _scales(text: str, option: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise InputError(f"{option}: expected comma-separated positive numbers; got {text!r}") from None
    if not values or any(not v > 0 for v in values):
        raise InputError(f"{option}: expected comma-separated positive numbers; got {text!r}")
    return values


def _plume_params(craft) -> PlumeParams:
    if craft.plume is None:
        raise InputError(f"{craft.source}: plume: no [plume] table; add one or pass --no-plume")
    return PlumeParams.from_mapping(craft.plume, source=str(craft.source))


def _any_params() -> PlumeParams:
    # firing_summary wants parameters even with plume=False; they are not used then.
    return PlumeParams(molar_mass_kg_mol=0.1, heat_capacity_ratio=1.4, stagnation_temperature_k=300.0,
                       wall_temperature_k=300.0)


@mpm.command("modes")
@click.argument("config", type=click.Path(path_type=Path))
@click.option("--scenario", "scenario_name", default="free_oscillation_continuous", show_default=True,
              help="Scenario whose mesh, stiffness scales and tethers are used.")
@click.option("--scenarios", "scenarios_path", type=click.Path(path_type=Path), default=DEFAULT_SCENARIOS,
              show_default=True, help="Scenario TOML file.")
@click.option("--resolution", type=RESOLUTION, help="Override: radial lines per quarter panel (even).")
@click.option("--stiffness-scale", type=float, help="Override: factor on the membrane's E h [1].")
@click.option("--tether-stiffness-scale", type=float, help="Override: factor on the tethers' EA [1].")
@click.option("--split-quadrants/--one-membrane", "split_quadrants", default=None,
              help="Override: four separate quarter panels, or one continuous membrane.")
@click.option("--shapes", type=int, default=mpm_checks.REDUCED_MODEL_SHAPES, show_default=True,
              help="Radial shapes (r - ra)^k, k = 1..SHAPES, of the prestressed FMM.")
@click.option("--full", is_flag=True,
              help="Also solve the MPM's own small out-of-plane modes, every particle's height free "
                   "(about a minute at resolution 16).")
@click.option("--force", is_flag=True, help="Solve even beyond the memory and wall-time limits (docs/errors.md).")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def modes(config, scenario_name, scenarios_path, resolution, stiffness_scale, tether_stiffness_scale,
          split_quadrants, shapes, full, force, as_json) -> None:
    """B0, B1, B2 [f / f_spin] of the scenario's sail from linear models, without time stepping.

    The FMM fed with the mesh's masses; the prestressed FMM (the FMM with the flap stiffness
    of the sail's own spinning prestress, sim/mpm/linear.py); with --full the MPM's own
    small-oscillation wx lines. Also kappa (the prestress's flap stiffness over the FMM's)
    and the share of the centrifugal load the tethers carry.
    """
    if shapes < 1:
        raise InputError(f"--shapes: must be >= 1; got {shapes}")
    craft = load_config(config)
    sc = with_overrides(load_scenario(scenario_name, scenarios_path), resolution=resolution,
                        stiffness_scale=stiffness_scale, tether_stiffness_scale=tether_stiffness_scale,
                        split_quadrants=split_quadrants)
    geometry = geometry_from_spacecraft(craft)
    check_resources(estimate_without_stepping(sc, geometry, full_modes=full), sc, force)
    spin = sc.spin_rate_hz or craft.spin_rate_hz
    pred = mpm_checks.linear_prediction(geometry, sc, spin, shapes=shapes, full=full)
    out = {"scenario": sc.name, "resolution": sc.resolution, "split_quadrants": sc.split_quadrants,
           "stiffness_scale": sc.stiffness_scale, "tether_stiffness_scale": sc.tether_stiffness_scale,
           "spin_rate_hz": spin, "kappa": pred.kappa, "tether_share": pred.tether_share,
           "fmm": list(pred.fmm), "prestressed_fmm": list(pred.reduced), "shapes": shapes,
           "mpm_linear": None if pred.mpm_linear is None else list(pred.mpm_linear)}
    if as_json:
        echo_json(out)
        return
    click.echo(f"{sc.name}: resolution {sc.resolution}, "
               f"{'quarter panels' if sc.split_quadrants else 'one continuous membrane'}, membrane E h x "
               f"{sc.stiffness_scale:g}, tether EA x {sc.tether_stiffness_scale:g}, spin {spin:g} Hz")
    click.echo(f"tethers carry {100 * pred.tether_share:.1f} % of the centrifugal load; "
               f"kappa (flap stiffness / I2 Omega^2) = {pred.kappa:.4f}")
    rows = [("FMM (mesh masses)", pred.fmm), (f"prestressed FMM ({shapes} shapes)", pred.reduced)]
    if pred.mpm_linear is not None:
        rows.append(("MPM, small oscillation", pred.mpm_linear))
    click.echo(f"{'model':<28} " + " ".join(f"{n:>7}" for n in MODE_NAMES) + "   [f / f_spin]")
    for name, b in rows:
        click.echo(f"{name:<28} " + " ".join(f"{v:7.4f}" for v in b))


@mpm.command("match-fmm")
@click.argument("peaks_path", type=click.Path(path_type=Path))
@click.option("--reference", "reference_path", type=click.Path(path_type=Path),
              help="Another run's peaks JSON (e.g. plume off): amplitude ratio per mode [1].")
@click.option("--config", type=click.Path(path_type=Path), default=DEFAULT_CONFIG, show_default=True,
              help="Spacecraft TOML whose FMM modes (paper form) are the targets.")
@click.option("--modes", "mode_names", default=",".join(MODE_NAMES[1:]), show_default=True,
              help=f"FMM modes to look for, comma separated ({', '.join(MODE_NAMES)}).")
@click.option("--tol", type=OPEN_FRACTION, default=0.03, show_default=True,
              help="Largest relative error of a peak against its mode [1]; exit 1 beyond it.")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON.")
def match_fmm(peaks_path, reference_path, config, mode_names, tol, as_json) -> None:
    """Peaks of PEAKS_PATH (a `spinsail peaks` JSON) near the FMM's modes [f / spin rate]; exit 1 if one misses."""
    fmm = mpm_checks.fmm_of_config(load_config(config))
    index = {name: k for k, name in enumerate(MODE_NAMES)}
    names = [m.strip() for m in mode_names.split(",") if m.strip()]
    bad = [m for m in names if m not in index]
    if bad or not names:
        raise InputError(f"--modes: expected names from {', '.join(MODE_NAMES)}; got {mode_names!r}")
    modes = {m: fmm["paper"][index[m]] for m in names}
    rows = mpm_analysis.compare_modes(modes, _peaks(peaks_path),
                                   None if reference_path is None else _peaks(reference_path), tol)
    for r in rows:
        r["fmm_exact_f_norm"] = float(fmm["exact"][index[r["mode"]]])
    if as_json:
        echo_json(rows)
    else:
        click.echo(f"{'mode':<4} {'FMM':>7} {'exact':>7} {'peak':>7} {'error':>8} {'ampl [rad/s]':>13}"
                   + (f" {'ref peak':>8} {'ref ampl':>10} {'ratio':>7}" if reference_path else ""))
        for r in rows:
            fmt = (lambda v, spec: "-" if v is None else format(v, spec))  # noqa: E731
            line = (f"{r['mode']:<4} {r['fmm_f_norm']:7.4f} {r['fmm_exact_f_norm']:7.4f} {fmt(r['f_norm'], '7.4f'):>7} "
                    f"{fmt(None if r['rel_error'] is None else 100 * r['rel_error'], '+7.2f'):>7}% "
                    f"{fmt(r['amplitude'], '13.4g'):>13}")
            if reference_path:
                line += (f" {fmt(r['ref_f_norm'], '8.4f'):>8} {fmt(r['ref_amplitude'], '10.4g'):>10} "
                         f"{fmt(r['amplitude_ratio'], '7.3f'):>7}")
            click.echo(line)
        click.echo("frequencies in units of the spin rate; FMM = paper form, exact = hinged-line form")
    missed = [r["mode"] for r in rows if not r["passed"]]
    if missed:
        raise CheckFailed(f"no peak within {100 * tol:g} % of FMM {', '.join(missed)}")


def _peaks(path: Path) -> list[dict]:
    return chain.read_peaks(path)[0].to_dict(orient="records")
