"""Environment pages from the env classes' docstrings, as Gymnasium's docs do.

The env classes document themselves in Gymnasium's layout (Description, Action Space,
Observation Space as a table, Rewards, Starting State, Episode End, Arguments, Version
History), in Markdown. At ``builder-inited`` each docstring is written, with its Sphinx
roles rewritten in MyST's syntax, to ``environments/_generated/<Class>.md``; the hand-written
environment pages include it, so the page and ``help(env)`` never disagree. In the API
reference those classes keep only their first line and a link to their page (autodoc reads
docstrings as reStructuredText, in which the Markdown tables do not parse).
"""

from __future__ import annotations

import importlib
import inspect
import re
from pathlib import Path
from typing import Any

ENV_CLASSES = {
    "intermittent_env.envs.leader.IntermittentMASEnv": "environments/leader",
    "intermittent_env.envs.parallel.IntermittentMASParallelEnv": "environments/parallel",
    "intermittent_env.envs.vector.IntermittentMASVectorEnv": "environments/vector",
    "intermittent_env.envs.team_env.IntermittentMASTeamEnv": "environments/team",
    "intermittent_env.envs.team_env.IntermittentMASTeamVectorEnv": "environments/team",
}
_ROLE = re.compile(r":(?:py:)?(mod|class|func|meth|attr|data|obj|exc):`([^`]+)`")


def _resolve(path: str) -> Any:
    module, _, name = path.rpartition(".")
    return getattr(importlib.import_module(module), name)


def to_myst(docstring: str, owner: str) -> str:
    """A docstring in Markdown with reStructuredText roles, as MyST Markdown; a bare
    method or attribute name is one of ``owner``'s (the class's full path)."""

    def role(m: re.Match) -> str:
        kind, target = m.group(1), m.group(2)
        if kind in ("meth", "attr") and "." not in target:
            target = f"{owner}.{target}"
        return f"{{py:{kind}}}`{target}`"

    return _ROLE.sub(role, inspect.cleandoc(docstring)) + "\n"


def write_pages(app: Any) -> None:
    out = Path(app.srcdir) / "environments" / "_generated"
    out.mkdir(parents=True, exist_ok=True)
    for path in ENV_CLASSES:
        cls = _resolve(path)
        target = out / f"{cls.__name__}.md"
        text = to_myst(cls.__doc__ or "", path)
        if not target.exists() or target.read_text() != text:  # no rebuild when unchanged
            target.write_text(text)


def short_docstring(app: Any, what: str, name: str, obj: Any, options: Any,
                    lines: list[str]) -> None:
    page = ENV_CLASSES.get(name)
    if what != "class" or page is None:
        return
    lines[:] = [f"The environment documented on :doc:`/{page}` (its docstring is that page)."]


def setup(app: Any) -> dict[str, Any]:
    app.connect("builder-inited", write_pages)
    app.connect("autodoc-process-docstring", short_docstring)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
