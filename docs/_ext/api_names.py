"""Two helpers for the API reference.

- ``public_data(module)`` (``all_public_data`` for conf.py): the module-level constants
  and type aliases a module defines (assigned at its top level, not private), for the
  autosummary template, which documents each with ``autodata`` (autosummary itself lists
  only data with a doc comment).
- Constants without a doc comment show no docstring (rather than their type's).
- A ``missing-reference`` resolver: a docstring may name an object by the path users
  import it from (``intermittent_env.mtl.parse``, a package's re-export) or, inside its own
  module, by its bare name (``Scenario``). Both resolve to where the object is documented,
  the module that defines it; a bare name only when exactly one documented object has it.
"""

from __future__ import annotations

import ast
import importlib
import inspect
from typing import Any

from sphinx.util.nodes import make_refnode

_SKIP = {"log", "logger"}


def public_data(module_name: str) -> list[str]:
    module = importlib.import_module(module_name)
    try:
        tree = ast.parse(inspect.getsource(module))
    except (OSError, TypeError):
        return []
    names: list[str] = []
    for node in tree.body:
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign)
                   else [])
        for target in targets:
            if isinstance(target, ast.Name) and not target.id.startswith("_") \
                    and target.id not in _SKIP and target.id not in names:
                value = getattr(module, target.id, None)
                if not (inspect.isclass(value) or inspect.isroutine(value)
                        or inspect.ismodule(value)):
                    names.append(target.id)
    return names


def _defined_at(path: str) -> str | None:
    """``module.qualname`` of the object ``path`` names, where it is defined."""
    parts = path.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
        if module and qualname:
            return f"{module}.{qualname}"
        return None
    return None


def resolve(app: Any, env: Any, node: Any, contnode: Any) -> Any:
    if node.get("refdomain") != "py":
        return None
    domain = env.get_domain("py")
    target = node["reftarget"].lstrip("~.")
    objects = domain.objects
    candidates = []
    where = _defined_at(target) if "." in target else None
    if where and where in objects:
        candidates = [where]
    else:
        module = node.get("py:module") or ""
        for name in (f"{module}.{target}", target):
            if name in objects:
                candidates = [name]
                break
        else:
            candidates = [name for name in objects if name.endswith("." + target)]
    if len(candidates) != 1:
        return None
    entry = objects[candidates[0]]
    return make_refnode(app.builder, node["refdoc"], entry.docname, entry.node_id, contnode,
                        candidates[0])


def drop_type_docstring(app: Any, what: str, name: str, obj: Any, options: Any,
                        lines: list[str]) -> None:
    """A constant without a doc comment would show its type's docstring (a dict's, an
    array's): show nothing instead."""
    own = inspect.getdoc(type(obj)) or ""
    if what in ("data", "attribute") and lines and own \
            and lines[0].strip() == own.splitlines()[0].strip():
        lines[:] = []


def all_public_data(packages: tuple[str, ...]) -> dict[str, list[str]]:
    """``public_data`` of every module of ``packages``."""
    import pkgutil

    out = {}
    for package in packages:
        root = importlib.import_module(package)
        out[package] = public_data(package)
        for info in pkgutil.walk_packages(root.__path__, prefix=f"{package}."):
            out[info.name] = public_data(info.name)
    return out


def setup(app: Any) -> dict[str, Any]:
    app.connect("missing-reference", resolve)
    app.connect("autodoc-process-docstring", drop_type_docstring)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
