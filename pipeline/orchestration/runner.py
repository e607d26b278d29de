"""A generic runner of declared stages: stale ones run, the others are up to date.

A :class:`Stage` is a record: what it reads (inputs), what it writes (outputs), and the
module-level function that makes the outputs with the arguments it is called with. The
runner derives the graph from the records alone (a stage waits for the last stage before it
that writes what it reads) and runs it in this process, or on dask with independent stages
side by side; either way the stages that wait on no heavy stage that runs come first.

A stage is up to date when its stamp (``.NAME.stamp.json`` beside its first output) holds
what it would hold now: the SHA-256 of every input's content (a product's provenance block
left out, so that the day or machine it was written on does not make its readers stale), the
arguments of its call (:func:`call_record`), the SHA-256 of the
source of every spinsail module its function reaches through imports (keyed by module
name, so a checkout and an installed package agree), and the size and SHA-256 of every
output, so that a product damaged after it was made is made again.
"""

from __future__ import annotations

import ast
import dataclasses
import hashlib
import importlib.util
import json
import math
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


def _type_checking_only(tree: ast.AST) -> set[int]:
    """ids of the import nodes inside ``if TYPE_CHECKING:`` blocks: annotations, never run."""
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped |= {id(inner) for part in node.body for inner in ast.walk(part)}
    return skipped


def direct_imports(name: str) -> set[str]:
    """The spinsail modules that module ``name`` imports, anywhere in its source (functions included),
    except under ``if TYPE_CHECKING:``: a module named only for type hints is not code the stage runs."""
    package = name if _is_package(name) else name.rpartition(".")[0]
    found: set[str] = set()
    tree = ast.parse(_source(name), filename=name)
    skipped = _type_checking_only(tree)
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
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

    The stamp records ``arguments`` themselves (:func:`call_record`): what reaches the function
    is what decides whether it runs again, so an argument can not change without a rerun.
    ``kind`` names the stage in its stamp and ``label`` in what the runner prints. ``function``
    must be a module-level function of a spinsail module: its module's imports are the stage's code.

    ``heavy``: a stage of minutes (an MPM member); the cheap stages that do not wait on a heavy
    one that runs are run first. ``provisional``: a first answer made before the heavy stages
    that its final stage (declared after it, writing the same outputs) waits on; it stamps
    nothing and runs only when such a heavy stage runs.
    """

    kind: str
    label: str
    function: Callable[..., object]
    arguments: Mapping[str, Any]
    inputs: tuple[Path, ...]
    outputs: tuple[Path, ...]
    heavy: bool = False
    provisional: bool = False

    @property
    def stamp(self) -> Path:
        return stamp_path(self.outputs[0])

    @property
    def module(self) -> str:
        return self.function.__module__


def stamp_path(product: Path) -> Path:
    return Path(product).with_name(f".{Path(product).name}.stamp.json")


def plain(value: Any, where: str = "arguments") -> Any:
    """An argument as its stamp holds it: JSON values, a dataclass as its fields, a path as its name.

    A path is recorded by its name only: what the file holds is the inputs' digests' business, and
    a folder moved or copied with its products stays up to date. Anything else is refused
    (TypeError naming the argument): a stamp must hold every value the function receives.
    """
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)  # NaN != NaN: the stamp would never match
    if isinstance(value, os.PathLike):
        return Path(value).name
    if isinstance(value, Mapping):
        return {str(k): plain(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name), f"{where}.{f.name}") for f in dataclasses.fields(value)}
    if type(value).__module__ == "numpy" and hasattr(value, "item"):
        return plain(value.item(), where)
    raise TypeError(f"{where}: a {type(value).__name__} is not a value a stamp can record; pass its plain values")


def call_record(arguments: Mapping[str, Any]) -> Any:
    """The arguments of a stage's call as its stamp holds them (key order does not matter)."""
    return json.loads(json.dumps(plain(arguments), sort_keys=True))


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
            "params": call_record(stage.arguments),
            "inputs": input_records(stage),
            "products": [product_record(p) for p in stage.outputs]}


def read_stamp(stage: Stage) -> dict[str, Any] | None:
    try:
        stamp = json.loads(stage.stamp.read_text(encoding="utf-8")) if stage.stamp.is_file() else None
    except (json.JSONDecodeError, UnicodeDecodeError, OSError):
        return None
    return stamp if isinstance(stamp, dict) and stamp.get("version") == STAMP_VERSION else None


def changed_keys(old: Any, new: Any, prefix: str = "") -> list[str]:
    """The dotted keys at which two stamp records differ, as deep as both go (``event.window_duration_s``)."""
    if isinstance(old, dict) and isinstance(new, dict):
        pairs = [(f"{prefix}.{k}" if prefix else str(k), old.get(k), new.get(k)) for k in sorted(set(old) | set(new))]
    elif isinstance(old, list) and isinstance(new, list) and len(old) == len(new) and prefix:
        pairs = [(f"{prefix}[{i}]", a, b) for i, (a, b) in enumerate(zip(old, new))]
    else:
        return []
    keys: list[str] = []
    for name, a, b in pairs:
        if a != b:
            keys += changed_keys(a, b, name) or [name]
    return keys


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
    params = call_record(stage.arguments)
    if stamp.get("params") != params:
        return "parameters changed: " + (", ".join(changed_keys(stamp.get("params"), params)) or "all")
    code = code_digests(stage.module)
    if stamp.get("code") != code:
        return "code changed: " + (", ".join(changed_keys(stamp.get("code"), code)) or "all")
    if stamp.get("kind") != stage.kind:
        return "stage kind changed"
    return None


# ---- the graph ----------------------------------------------------------------------------------

def producers(stages: Sequence[Stage]) -> dict[Path, int]:
    """{output path: index of the final stage that writes it}; two final stages may not write one file
    (a provisional stage writes what its final stage writes again)."""
    made: dict[Path, int] = {}
    for i, stage in enumerate(stages):
        for p in stage.outputs:
            if p in made and not stages[made[p]].provisional:
                raise RuntimeError(f"{p}: written by both {stages[made[p]].label!r} and {stage.label!r}")
            made[p] = i
    return made


def dependencies(stages: Sequence[Stage]) -> list[set[int]]:
    """For each stage, the stages it waits for: the last one before it that writes each of its inputs,
    and a provisional stage that writes its outputs first. A writer must come before its readers."""
    producers(stages)  # two final writers of one file: refused
    writers: dict[Path, list[int]] = {}
    for i, stage in enumerate(stages):
        for p in stage.outputs:
            writers.setdefault(p, []).append(i)
    deps = []
    for i, stage in enumerate(stages):
        before: set[int] = set()
        for p in stage.inputs:
            earlier = [j for j in writers.get(p, []) if j < i]
            if writers.get(p) and not earlier:
                raise RuntimeError(f"{stage.label!r} is declared before a stage whose output it reads")
            if earlier:
                before.add(earlier[-1])
        before |= {j for p in stage.outputs for j in writers[p] if j < i}
        deps.append(before)
    return deps


def upstream(deps: Sequence[set[int]], index: int) -> set[int]:
    """Every stage that stage ``index`` waits for, directly or through others."""
    seen: set[int] = set()
    todo = list(deps[index])
    while todo:
        j = todo.pop()
        if j not in seen:
            seen.add(j)
            todo.extend(deps[j])
    return seen


def final_of(stages: Sequence[Stage], index: int) -> int:
    """The final stage that writes again what provisional stage ``index`` writes."""
    return next(j for j in range(index + 1, len(stages))
                if not stages[j].provisional and stages[index].outputs[0] in stages[j].outputs)


@dataclass(frozen=True)
class Decision:
    """A stage of a plan and why it runs (None: it is up to date)."""

    stage: Stage
    reason: str | None


def plan(stages: Sequence[Stage], force: bool = False) -> list[Decision]:
    """What a run would do, without running anything: each stage with why it would run.

    A stage that reads an output of a stage that runs would run too (its input is made
    again); in a run it may yet turn out up to date, when that output comes back the same.
    A provisional stage runs when its final stage runs and waits on a heavy stage that runs.
    """
    deps = dependencies(stages)
    reasons: list[str | None] = []
    for i, stage in enumerate(stages):
        if stage.provisional:
            reasons.append(None)  # decided below, once its final stage is
            continue
        missing = [p for p in stage.outputs if not p.exists()]
        # what the stages it waits for make again (a set: the report reads the products of every event)
        made_again = {p for j in deps[i] if reasons[j] for p in stages[j].outputs}
        remade = [p for p in stage.inputs if p in made_again]
        if missing:
            reason = f"missing: {missing[0]}"
        elif remade:
            reason = f"input made again: {remade[0]}"
        else:
            reason = why_stale(stage, force)
        reasons.append(reason)
    for i, stage in enumerate(stages):
        if stage.provisional:
            final = final_of(stages, i)
            heavy = [j for j in upstream(deps, final) if stages[j].heavy and reasons[j]]
            if reasons[final] and heavy:
                reasons[i] = f"a first answer while {len(heavy)} heavy stage(s) run"
    return [Decision(stage, reason) for stage, reason in zip(stages, reasons, strict=True)]


def schedule(stages: Sequence[Stage], decisions: Sequence[Decision]) -> tuple[list[int], set[int], set[int]]:
    """(the order to judge the stages in, the heavy stages that run, the front: the stages that wait
    on none of them). The front comes first, so that its answers are written within seconds."""
    deps = dependencies(stages)
    held = {i for i, d in enumerate(decisions) if stages[i].heavy and d.reason}
    front = {i for i in range(len(stages)) if i not in held and not (upstream(deps, i) & held)}
    order = sorted(range(len(stages)), key=lambda i: (i not in front, i))
    return order, held, front


# ---- running ------------------------------------------------------------------------------------

def call_stage(function: Callable[..., object], arguments: Mapping[str, Any], preset: str | None = None,
               label: str = "") -> float:
    """Run one stage's function (in this process or on a dask worker); returns its wall time [s].

    The products it writes record ``preset`` in their provenance (:func:`spinsail.core.provenance.run_preset`);
    what it reports of its progress goes to the driver under ``label``
    (:mod:`spinsail.pipeline.orchestration.reporting`). An error that a worker could not send back
    (a MemoryError, an exception that does not pickle) is raised as
    :class:`~spinsail.pipeline.orchestration.cluster.TaskFailed` with its message.
    """
    from spinsail.core.provenance import run_preset
    from spinsail.pipeline.orchestration.cluster import sendable
    from spinsail.pipeline.orchestration.reporting import running

    start = time.perf_counter()
    try:
        with run_preset(preset), running(label):
            function(**arguments)
    except Exception as exc:  # as the worker can send it back (cluster.sendable), else as it is
        error = sendable(exc, label)
        if error is exc:
            raise
    else:
        return time.perf_counter() - start
    # Raised out here, the replacement has no __context__: a worker pickles the chain of causes too.
    raise error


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
    """Runs the stale stages of a list; records what ran and what was up to date, in plan order.

    It prints a ``[k/N]`` counter of the stages started and of those finished; the progress that
    heavy stages report (an MPM member's simulated time) goes to ``display``
    (:class:`spinsail.pipeline.orchestration.progress.Display`: bars in a terminal, else plain lines).
    """

    report: Callable[[str], None] = lambda line: None
    force: bool = False
    protected: Sequence[Path] = ()  # files no stage may write (the campaign's inputs)
    preset: str | None = None  # the campaign preset, recorded in the products' provenance
    records: list[StageRecord] = field(default_factory=list)
    bars: bool = False  # progress bars of heavy stages (a terminal) instead of plain lines
    _started: int = 0
    _total: int = 0
    _display: Any = None

    @property
    def ran(self) -> list[str]:
        return [r.label for r in self.records if r.ran]

    def _say(self, line: str) -> None:
        (self._display.say if self._display is not None else self.report)(line)

    def _count(self, what: str) -> str:
        return f"[{what} {len(self.records) if what == 'done' else self._started}/{self._total}]"

    def _skip(self, index: int, stage: Stage, why: str = "up to date") -> None:
        self.records.append(StageRecord(index, stage.kind, stage.label, stage.outputs[0], False))
        self._started += 1
        self._say(f"{self._count('done')} {stage.label}: {why}")

    def _start(self, stage: Stage) -> None:
        refuse_writing_inputs(stage.outputs, self.protected)  # the plan was checked; this catches what it missed
        stage.stamp.unlink(missing_ok=True)  # stale until the outputs are complete
        self._started += 1
        self._say(f"{self._count('started')} {stage.label} ...")

    def _finish(self, index: int, stage: Stage, reason: str, wall_s: float) -> None:
        if self._display is not None:
            self._display.finished(stage.label)
        if not stage.provisional:  # a first answer is written again by its final stage: no stamp
            write_text(stage.stamp, json.dumps(stamp_of(stage), indent=1, sort_keys=True) + "\n")
        self.records.append(StageRecord(index, stage.kind, stage.label, stage.outputs[0], True, wall_s, reason))
        self._say(f"{self._count('done')} {stage.label}: done in {wall_s:.1f} s -> {stage.outputs[0]}")

    def _judge(self, index: int, stage: Stage, decided: Decision) -> str | None:
        """Why the stage runs now (None: it does not; recorded as such)."""
        if stage.provisional:
            if decided.reason is None:
                self._skip(index, stage, "not needed (nothing it would wait for runs)")
            return decided.reason
        reason = why_stale(stage, self.force)
        if reason is None:
            self._skip(index, stage)
        return reason

    def run(self, stages: Sequence[Stage], *, workers: int | None = None, scheduler: str | None = None,
            decisions: Sequence[Decision] | None = None) -> None:
        """Run the stale ``stages``: in this process for one worker, else on dask; the front first.

        ``workers``: LocalCluster worker processes (None: one per core); ``scheduler``: the address
        of an existing dask scheduler. A stage is judged just before it would run, once the stages
        it reads from are done, so an output made again with the same bytes leaves its readers be.
        ``decisions``: the plan of ``stages`` if the caller made it already.
        The heavy stages that run wait until the front (every stage that does not wait on one of
        them) is done: dask does not take a worker back from a task it started.
        """
        from spinsail.pipeline.orchestration import progress

        deps = dependencies(stages)
        decisions = plan(stages, self.force) if decisions is None else decisions
        order, held, front = schedule(stages, decisions)
        first = len(self.records)
        self._started, self._total = len(self.records), len(self.records) + len(stages)
        n_workers = workers or os.cpu_count() or 1
        # A cluster pays off only for two stages or more; one worker runs in order, front first.
        may_run = 0 if scheduler is None and n_workers == 1 else sum(1 for d in decisions if d.reason)
        with progress.Display(self.report, self.bars) as display:
            self._display = display
            try:
                if scheduler is None and may_run <= 1:
                    with progress.in_process(display):
                        self._run_in_order(stages, decisions, order)
                else:
                    from spinsail.pipeline.orchestration.cluster import dask_client

                    with dask_client(None if scheduler is not None else min(n_workers, may_run),
                                     scheduler) as client, progress.from_workers(client, display):
                        self._run_on_dask(stages, decisions, deps, order, held, front, client)
            finally:
                self._display = None
        self.records[first:] = sorted(self.records[first:], key=lambda r: r.index)

    def _run_in_order(self, stages: Sequence[Stage], decisions: Sequence[Decision], order: Sequence[int]) -> None:
        for index in order:
            stage = stages[index]
            reason = self._judge(index, stage, decisions[index])
            if reason is not None:
                self._start(stage)
                self._finish(index, stage, reason, call_stage(stage.function, stage.arguments, self.preset,
                                                              stage.label))

    def _run_on_dask(self, stages: Sequence[Stage], decisions: Sequence[Decision], deps: list[set[int]],
                     order: Sequence[int], held: set[int], front: set[int], client) -> None:
        # as_completed waits on a thread queue, where a Ctrl-C lands cleanly; a blocking
        # distributed.wait would be cut inside the client's event loop, which logs a traceback.
        from dask.distributed import as_completed

        waiting = list(order)
        done: set[int] = set()
        running: dict[Any, tuple[int, str]] = {}  # future -> (stage, why it runs)
        completed = as_completed()

        def ready() -> list[int]:
            free = front <= done  # the heavy stages wait for the front
            return [i for i in waiting if deps[i] <= done and (free or i not in held)]

        while waiting or running:
            now = ready()
            while now:  # a stage found up to date may make others ready at once
                for index in now:
                    waiting.remove(index)
                    stage = stages[index]
                    reason = self._judge(index, stage, decisions[index])
                    if reason is None:
                        done.add(index)
                        continue
                    self._start(stage)
                    # cheap before heavy among the tasks queued at once (dask runs higher first)
                    future = client.submit(call_stage, stage.function, stage.arguments, self.preset, stage.label,
                                           key=f"stage-{index}-{stage.kind}", pure=False,
                                           priority=0 if stage.heavy else 10)
                    running[future] = (index, reason)
                    completed.add(future)
                now = ready()
            if not running:
                continue
            future = next(completed)
            index, reason = running.pop(future)
            wall_s = future.result()
            self._finish(index, stages[index], reason, wall_s)
            done.add(index)


def refuse_writing_inputs(products: Iterable[Path], inputs: Sequence[Path]) -> None:
    """Refuse (InputError naming both) a product, or its stamp, that is one of ``inputs`` on disk."""
    refuse_overwrite_of_inputs([p for product in products for p in (product, stamp_path(Path(product)))], *inputs)
