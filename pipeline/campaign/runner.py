"""A generic runner of declared stages: stale ones run, the others are up to date.

A :class:`Stage` is a record: what it reads (inputs), what it writes (outputs), the
parameters its stamp records, and the module-level function that makes the outputs. The
runner derives the graph from the records alone (a stage depends on the stages whose
outputs it reads) and runs it in this process in the order declared, or on dask with
independent stages side by side.

A stage is up to date when its stamp (``.NAME.stamp.json`` beside its first output) holds
what it would hold now: the SHA-256 of every input's content (a product's provenance block
left out, so that the day or machine it was written on does not make its readers stale), the parameters, the SHA-256 of the
source of every spinsail module its function reaches through imports (keyed by module
name, so a checkout and an installed package agree), and the size and SHA-256 of every
output, so that a product damaged after it was made is made again.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import json
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from spinsail.core.atomic import refuse_overwrite_of_inputs, sha256_of, write_text
from spinsail.core.errors import InputError

STAMP_VERSION = 2
PACKAGE = "spinsail"


# ---- the code a stage depends on --------------------------------------------------------------

def _is_package(name: str) -> bool:
    spec = _spec(name)
    return spec is not None and spec.submodule_search_locations is not None


@cache
def _spec(name: str):
    """The module spec of ``name``, or None when it is not a module (a function imported by name)."""
    parent = name.rpartition(".")[0]
    if parent and not _is_package(parent):
        return None  # ``from spinsail.x import f``: f is an attribute of module x, not a module
    try:
        return importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None


def _source(name: str) -> bytes:
    spec = _spec(name)
    if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
        raise RuntimeError(f"module {name}: no Python source found")
    return Path(spec.origin).read_bytes()


def _with_parents(name: str) -> list[str]:
    """``a.b.c`` -> [a, a.b, a.b.c]: importing a module runs its packages' ``__init__`` too."""
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def direct_imports(name: str) -> set[str]:
    """The spinsail modules that module ``name`` imports, anywhere in its source (functions included)."""
    package = name if _is_package(name) else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(_source(name), filename=name)):
        if isinstance(node, ast.Import):
            candidates = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            candidates = [module] + [f"{module}.{alias.name}" for alias in node.names]
        else:
            continue
        for candidate in candidates:
            if candidate.split(".")[0] == PACKAGE and _spec(candidate) is not None:
                found.update(_with_parents(candidate))
    found.discard(name)
    return found


@cache
def imported_modules(name: str) -> tuple[str, ...]:
    """``name`` and every spinsail module it reaches through imports, sorted (third-party ones are not followed)."""
    seen: set[str] = set()
    todo = _with_parents(name)
    while todo:
        module = todo.pop()
        if module not in seen:
            seen.add(module)
            todo.extend(direct_imports(module) - seen)
    return tuple(sorted(seen))


@cache
def module_digest(name: str) -> str:
    return hashlib.sha256(_source(name)).hexdigest()


def code_digests(module: str) -> dict[str, str]:
    """{module name: SHA-256 of its source} for every spinsail module that ``module`` reaches."""
    return {name: module_digest(name) for name in imported_modules(module)}


def code_hash(module: str) -> str:
    """One SHA-256 over the sorted (module name, source SHA-256) pairs of :func:`code_digests`."""
    return hashlib.sha256(json.dumps(sorted(code_digests(module).items())).encode()).hexdigest()


# ---- stages and their stamps ------------------------------------------------------------------

@dataclass(frozen=True)
class Stage:
    """One stage: ``function(**arguments)`` reads ``inputs`` and writes ``outputs``.

    ``params`` are what the stamp records of the stage's settings (JSON-able); ``kind`` names
    the stage in its stamp and ``label`` in what the runner prints. ``function`` must be a
    module-level function of a spinsail module: its module's imports are the stage's code.
    """

    kind: str
    label: str
    function: Callable[..., object]
    arguments: Mapping[str, Any]
    inputs: tuple[Path, ...]
    outputs: tuple[Path, ...]
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def stamp(self) -> Path:
        return stamp_path(self.outputs[0])

    @property
    def module(self) -> str:
        return self.function.__module__


def stamp_path(product: Path) -> Path:
    return Path(product).with_name(f".{Path(product).name}.stamp.json")


def _plain(params: Mapping[str, Any]) -> Any:
    """Parameters as their stamp holds them (JSON types; anything else as its text)."""
    return json.loads(json.dumps(params, sort_keys=True, default=str))


def product_record(path: Path) -> list:
    """[file name, size in bytes, SHA-256] of a product, as its stamp holds it."""
    return [path.name, path.stat().st_size, sha256_of(path)]


def input_records(stage: Stage) -> list[list[str]]:
    """[file name, digest of its content] of each input, in order (names may repeat).

    The digest leaves a product's provenance block out (:func:`spinsail.core.products.content_digest`):
    an input written again on another day, with the same content, leaves the stage up to date.
    """
    from spinsail.core.products import content_digest  # pyarrow, only once a stage is judged

    return [[p.name, content_digest(p)] for p in stage.inputs]


def stamp_of(stage: Stage) -> dict[str, Any]:
    """What the stage's stamp holds once its outputs are made (all of them must exist)."""
    return {"version": STAMP_VERSION, "kind": stage.kind, "code": code_digests(stage.module),
            "params": _plain(stage.params),
            "inputs": input_records(stage),
            "products": [product_record(p) for p in stage.outputs]}


def read_stamp(stage: Stage) -> dict[str, Any] | None:
    try:
        stamp = json.loads(stage.stamp.read_text(encoding="utf-8")) if stage.stamp.is_file() else None
    except (json.JSONDecodeError, UnicodeDecodeError, OSError):
        return None
    return stamp if isinstance(stamp, dict) and stamp.get("version") == STAMP_VERSION else None


def _changed_keys(old: Any, new: Any) -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        return sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    return []


def why_stale(stage: Stage, force: bool = False) -> str | None:
    """Why ``stage`` must run (missing, damaged, input, parameters, code), or None when it is up to date.

    Every input must exist (a missing one is refused: InputError naming it).
    """
    missing = [p for p in stage.outputs if not p.exists()]
    if missing:
        return f"missing: {missing[0]}"
    absent = [p for p in stage.inputs if not p.is_file()]
    if absent:
        raise InputError(f"{absent[0]}: input of the {stage.kind} stage is missing")
    if force:
        return "forced (--force)"
    stamp = read_stamp(stage)
    if stamp is None:
        return f"no stamp: {stage.stamp}"
    recorded = {row[0]: row[1:] for row in stamp.get("products") or [] if isinstance(row, list) and row}
    for p in stage.outputs:
        size, digest = (recorded.get(p.name) or [None, None])[:2]
        if size != p.stat().st_size or digest != sha256_of(p):
            return f"damaged: {p} (its size or SHA-256 is not the one stamped)"
    inputs = input_records(stage)
    if stamp.get("inputs") != inputs:
        changed = [p.name for p, row in zip(stage.inputs, inputs, strict=True) if row not in (stamp.get("inputs") or [])]
        return "input changed: " + (", ".join(changed) or "the list of inputs")
    params = _plain(stage.params)
    if stamp.get("params") != params:
        return "parameters changed: " + (", ".join(_changed_keys(stamp.get("params"), params)) or "all")
    code = code_digests(stage.module)
    if stamp.get("code") != code:
        return "code changed: " + (", ".join(_changed_keys(stamp.get("code"), code)) or "all")
    if stamp.get("kind") != stage.kind:
        return "stage kind changed"
    return None


# ---- the graph ----------------------------------------------------------------------------------

def producers(stages: Sequence[Stage]) -> dict[Path, int]:
    """{output path: index of the stage that writes it}; two stages may not write one file."""
    made: dict[Path, int] = {}
    for i, stage in enumerate(stages):
        for p in stage.outputs:
            if p in made:
                raise RuntimeError(f"{p}: written by both {stages[made[p]].label!r} and {stage.label!r}")
            made[p] = i
    return made


def dependencies(stages: Sequence[Stage]) -> list[set[int]]:
    """For each stage, the stages whose outputs it reads; they must come before it in ``stages``."""
    made = producers(stages)
    deps = []
    for i, stage in enumerate(stages):
        before = {made[p] for p in stage.inputs if p in made}
        if any(j >= i for j in before):
            raise RuntimeError(f"{stage.label!r} is declared before a stage whose output it reads")
        deps.append(before)
    return deps


@dataclass(frozen=True)
class Decision:
    """A stage of a plan and why it runs (None: it is up to date)."""

    stage: Stage
    reason: str | None


def plan(stages: Sequence[Stage], force: bool = False) -> list[Decision]:
    """What a run would do, without running anything: each stage with why it would run.

    A stage that reads an output of a stage that runs would run too (its input is made
    again); in a run it may yet turn out up to date, when that output comes back the same.
    """
    deps = dependencies(stages)
    decisions: list[Decision] = []
    for i, stage in enumerate(stages):
        missing = [p for p in stage.outputs if not p.exists()]
        remade = [p for p in stage.inputs if any(decisions[j].reason and p in stages[j].outputs for j in deps[i])]
        if missing:
            reason = f"missing: {missing[0]}"
        elif remade:
            reason = f"input made again: {remade[0]}"
        else:
            reason = why_stale(stage, force)
        decisions.append(Decision(stage, reason))
    return decisions


# ---- running ------------------------------------------------------------------------------------

def call_stage(function: Callable[..., object], arguments: Mapping[str, Any], preset: str | None = None) -> float:
    """Run one stage's function (in this process or on a dask worker); returns its wall time [s].

    The products it writes record ``preset`` in their provenance (:func:`spinsail.core.provenance.run_preset`).
    """
    from spinsail.core.provenance import run_preset

    start = time.perf_counter()
    with run_preset(preset):
        function(**arguments)
    return time.perf_counter() - start


@dataclass
class StageRecord:
    index: int  # the stage's place in the plan
    kind: str
    label: str
    product: Path
    ran: bool
    wall_s: float = 0.0
    reason: str | None = None


@dataclass
class Runner:
    """Runs the stale stages of a list; records what ran and what was up to date, in plan order."""

    report: Callable[[str], None] = lambda line: None
    force: bool = False
    protected: Sequence[Path] = ()  # files no stage may write (the campaign's inputs)
    preset: str | None = None  # the campaign preset, recorded in the products' provenance
    records: list[StageRecord] = field(default_factory=list)

    @property
    def ran(self) -> list[str]:
        return [r.label for r in self.records if r.ran]

    def _up_to_date(self, index: int, stage: Stage) -> None:
        self.records.append(StageRecord(index, stage.kind, stage.label, stage.outputs[0], False))
        self.report(f"[{len(self.records)}] {stage.label}: up to date")

    def _start(self, stage: Stage) -> None:
        refuse_writing_inputs(stage.outputs, self.protected)  # the plan was checked; this catches what it missed
        stage.stamp.unlink(missing_ok=True)  # stale until the outputs are complete
        self.report(f"[{len(self.records) + 1}] {stage.label} ...")

    def _finish(self, index: int, stage: Stage, reason: str, wall_s: float) -> None:
        write_text(stage.stamp, json.dumps(stamp_of(stage), indent=1, sort_keys=True) + "\n")
        self.records.append(StageRecord(index, stage.kind, stage.label, stage.outputs[0], True, wall_s, reason))
        self.report(f"[{len(self.records)}] {stage.label}: done in {wall_s:.1f} s -> {stage.outputs[0]}")

    def run(self, stages: Sequence[Stage], *, workers: int | None = None, scheduler: str | None = None) -> None:
        """Run the stale ``stages``: in this process in order for one worker, else on dask.

        ``workers``: LocalCluster worker processes (None: one per core); ``scheduler``: the address
        of an existing dask scheduler. A stage is judged just before it would run, once the stages
        it reads from are done, so an output made again with the same bytes leaves its readers be.
        """
        deps = dependencies(stages)
        first = len(self.records)
        n_workers = workers or os.cpu_count() or 1
        # A cluster pays off only for two stages or more; one worker runs in order, as declared.
        may_run = 0 if scheduler is None and n_workers == 1 else sum(1 for d in plan(stages, self.force) if d.reason)
        if scheduler is None and may_run <= 1:
            self._run_in_order(stages)
        else:
            from spinsail.pipeline.campaign.cluster import dask_client

            with dask_client(None if scheduler is not None else min(n_workers, may_run), scheduler) as client:
                self._run_on_dask(stages, deps, client)
        self.records[first:] = sorted(self.records[first:], key=lambda r: r.index)

    def _run_in_order(self, stages: Sequence[Stage]) -> None:
        for index, stage in enumerate(stages):
            reason = why_stale(stage, self.force)
            if reason is None:
                self._up_to_date(index, stage)
                continue
            self._start(stage)
            self._finish(index, stage, reason, call_stage(stage.function, stage.arguments, self.preset))

    def _run_on_dask(self, stages: Sequence[Stage], deps: list[set[int]], client) -> None:
        # as_completed waits on a thread queue, where a Ctrl-C lands cleanly; a blocking
        # distributed.wait would be cut inside the client's event loop, which logs a traceback.
        from dask.distributed import as_completed

        waiting = list(range(len(stages)))
        done: set[int] = set()
        running: dict[Any, tuple[int, str]] = {}  # future -> (stage, why it runs)
        completed = as_completed()
        while waiting or running:
            ready = [i for i in waiting if deps[i] <= done]
            while ready:  # a stage found up to date may make others ready at once
                for index in ready:
                    waiting.remove(index)
                    stage = stages[index]
                    reason = why_stale(stage, self.force)
                    if reason is None:
                        self._up_to_date(index, stage)
                        done.add(index)
                        continue
                    self._start(stage)
                    future = client.submit(call_stage, stage.function, stage.arguments, self.preset,
                                           key=f"stage-{index}-{stage.kind}", pure=False)
                    running[future] = (index, reason)
                    completed.add(future)
                ready = [i for i in waiting if deps[i] <= done]
            if not running:
                continue
            future = next(completed)
            index, reason = running.pop(future)
            self._finish(index, stages[index], reason, future.result())
            done.add(index)


def refuse_writing_inputs(products: Iterable[Path], inputs: Sequence[Path]) -> None:
    """Refuse (InputError naming both) a product, or its stamp, that is one of ``inputs`` on disk."""
    for product in products:
        refuse_overwrite_of_inputs([product, stamp_path(Path(product))], *inputs)
