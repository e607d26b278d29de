"""`spinsail docs`: the documentation pages installed with the package, printed in the terminal.

The pages are the repository's docs/*.md, shipped as package data (``spinsail.docs``), so
that what ``--help`` cites is there for a user of the wheel too.
"""

from __future__ import annotations

from importlib import resources

import click

DOCS_PACKAGE = "spinsail.docs"


def pages() -> dict[str, str]:
    """Topic (a page's file name without .md) -> the page's title (its first heading)."""
    out = {}
    for entry in sorted(resources.files(DOCS_PACKAGE).iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".md"):
            first = next((line for line in entry.read_text(encoding="utf-8").splitlines() if line.startswith("#")), "")
            out[entry.name[:-3]] = first.lstrip("#").strip()
    return out


def page_text(topic: str) -> str:
    """The text of page ``topic``; click.BadParameter naming the topics there are otherwise."""
    known = pages()
    name = topic[:-3] if topic.endswith(".md") else topic
    name = name.removeprefix("docs/")
    if name not in known:
        raise click.BadParameter(f"no page {topic!r}; the pages: {', '.join(known)}", param_hint="TOPIC")
    return (resources.files(DOCS_PACKAGE) / f"{name}.md").read_text(encoding="utf-8")


@click.command()
@click.argument("topic", required=False, metavar="[TOPIC]")
def docs(topic: str | None) -> None:
    """Print documentation page TOPIC (campaigns, errors, ingest-mapping, ...): the pages --help cites.

    Without TOPIC, the list of pages with their titles. `docs/campaigns.md` and `campaigns.md`
    name the page `campaigns` as well. Pipe into a pager for long pages:
    `spinsail docs campaigns | less`.
    """
    if topic is None:
        known = pages()
        width = max(map(len, known))
        for name, title in known.items():
            click.echo(f"{name:<{width}}  {title}")
        return
    click.echo(page_text(topic), nl=False)
