"""The bundled example campaigns, written into a folder of the user's (``spinsail example``).

An installed spinsail carries the IKAROS campaign as package data (``spinsail.data.ikaros``,
the repository's ``data/ikaros/``) and the craft and scenario configs (``spinsail.sim.configs``).
In the repository the campaign names its configs as ``../../sim/configs/...``; written out,
every file sits in one folder and the campaign names them by file name, so that
``spinsail validate DIR/campaign.toml`` runs wherever DIR is.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from spinsail.core.atomic import atomic_paths
from spinsail.core.errors import InputError
from spinsail.pipeline.analysis.events import bundled_catalogue

# example name -> (package holding its data files, package holding its configs)
EXAMPLES = {"ikaros": ("spinsail.data.ikaros", "spinsail.sim.configs")}
CAMPAIGN = "campaign.toml"
# [campaign] keys that name a config file (docs/campaigns.md)
CONFIG_KEYS = ("craft", "scenarios")
_DATA_SUFFIXES = (".toml", ".csv", ".json")
# First lines of a written campaign: the repository's own comments name repository paths.
_WRITTEN_NOTE = ("# Written by `spinsail example`{what}: every file this campaign names sits beside it.\n"
                 "# Run: spinsail validate campaign.toml --preset ci --out outputs (from this folder)\n\n")
_HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")


# The catalogue `spinsail window` and `spinsail events list` read when given none.
IKAROS_CATALOGUE_HELP = "the bundled IKAROS catalogue, events.toml of `spinsail example ikaros`"


def ikaros_catalogue() -> Path:
    """The installed IKAROS event catalogue's path (package data; the repository's data/ikaros/events.toml)."""
    return bundled_catalogue()


@dataclass(frozen=True)
class ExampleFile:
    """One file of an example: its name in the folder written and its bytes."""

    name: str
    data: bytes


def _package_files(package: str) -> list[ExampleFile]:
    """The data files of a data-only package, by name (its Python files excluded)."""
    root = resources.files(package)
    return sorted((ExampleFile(f.name, f.read_bytes()) for f in root.iterdir()
                   if f.is_file() and f.name.endswith(_DATA_SUFFIXES)), key=lambda f: f.name)


def _drop_mpm(value):
    """A parsed TOML value without any table or key named ``mpm``, at any depth, nor the tables
    that held only such tables (``[preset.ci.event.deployment.mpm]`` alone makes ``deployment``)."""
    if isinstance(value, dict):
        kept = {k: _drop_mpm(v) for k, v in value.items() if k != "mpm"}
        return {k: v for k, v in kept.items() if v != {} or value[k] == {}}
    if isinstance(value, list):
        return [_drop_mpm(v) for v in value]
    return value


def expected_campaign(campaign: dict, config_names: dict[str, str], mpm: bool) -> dict:
    """What the written campaign must parse to: configs by file name, no MPM tables without ``mpm``."""
    out = dict(campaign, campaign={**campaign["campaign"], **config_names})
    return out if mpm else _drop_mpm(out)


def rewrite_campaign(text: str, config_names: dict[str, str], mpm: bool = True) -> str:
    """The campaign's text with its config paths replaced by ``config_names`` and, without
    ``mpm``, its MPM tables (``[event.mpm]``, ``[preset.*.mpm]``...) removed.

    The text is edited line by line so that the campaign's comments, which explain every
    value, survive; the result is checked against :func:`expected_campaign` of the parsed
    original, so an edit that changed anything else is an error, not a silent change.
    """
    lines, section, dropping = [], "", False
    for line in text.splitlines(keepends=True):
        header = _HEADER.match(line)
        if header:
            section = header.group(1)
            dropping = not mpm and "mpm" in [part.strip() for part in section.split(".")]
        if dropping:
            continue
        key = re.match(r"^(\s*)([A-Za-z_]+)(\s*=\s*)\"[^\"]*\"(.*)$", line, re.DOTALL)
        if section == "campaign" and key and key.group(2) in config_names:
            line = f'{key.group(1)}{key.group(2)}{key.group(3)}"{config_names[key.group(2)]}"{key.group(4)}'
        lines.append(line)
    out = _WRITTEN_NOTE.format(what="" if mpm else ", without its MPM runs (--no-mpm)") + "".join(lines)
    if tomllib.loads(out) != expected_campaign(tomllib.loads(text), config_names, mpm):
        raise RuntimeError("the example campaign's rewrite changed more than its config paths and MPM tables")
    return out


def example_files(name: str, mpm: bool = True) -> list[ExampleFile]:
    """Every file of the bundled example ``name``, the campaign rewritten for one folder."""
    if name not in EXAMPLES:
        raise InputError(f"example {name!r}: no such example; give one of {', '.join(sorted(EXAMPLES))}")
    data_package, config_package = EXAMPLES[name]
    files = {f.name: f for f in _package_files(data_package)}
    configs = _package_files(config_package)
    campaign_text = files[CAMPAIGN].data.decode("utf-8")
    campaign = tomllib.loads(campaign_text)["campaign"]
    config_names = {key: Path(campaign[key]).name for key in CONFIG_KEYS if key in campaign}
    by_name = {f.name for f in configs}
    missing = sorted(set(config_names.values()) - by_name)
    if missing:
        raise RuntimeError(f"example {name}: its campaign names configs that are not bundled: {missing}")
    clash = sorted(by_name & set(files))
    if clash:
        raise RuntimeError(f"example {name}: data and config files share names: {clash}")
    files[CAMPAIGN] = ExampleFile(CAMPAIGN, rewrite_campaign(campaign_text, config_names, mpm).encode("utf-8"))
    return sorted([*files.values(), *configs], key=lambda f: f.name)


def write_example(name: str, folder: str | Path, force: bool = False, mpm: bool = True) -> list[Path]:
    """Write the bundled example ``name`` into ``folder``; the paths written.

    Refuses (InputError) when any of its files exists already, unless ``force``; all files
    are written as one unit (spinsail.core.atomic): on an error none is left half-written.
    """
    folder = Path(folder)
    files = example_files(name, mpm=mpm)
    dests = [folder / f.name for f in files]
    existing = [d for d in dests if d.exists() or d.is_symlink()]
    if existing and not force:
        shown = ", ".join(d.name for d in existing[:3]) + (" ..." if len(existing) > 3 else "")
        raise InputError(f"{folder}: {len(existing)} of the example's files exist already ({shown}); "
                         "choose an empty folder or give --force to overwrite them")
    with atomic_paths(*dests) as temps:
        for tmp, f in zip(temps, files):
            tmp.write_bytes(f.data)
    return dests
