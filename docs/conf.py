"""Sphinx configuration of the intermittent-mas documentation (Farama's convention: Sphinx,
the furo theme, MyST Markdown pages, an API reference from the docstrings and a gallery of
examples executed at build time).

Build it with ``sphinx-build -W --keep-going -n -b html docs docs/_build/html`` (the README's
docs command; ``tests/test_package.py`` runs the same build in the package suite, which
``.ci/run`` runs in CI).
"""

from __future__ import annotations

import os
import sys
from importlib.metadata import version as _version
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS))  # _ext: the docs' own Sphinx hooks

from _ext import api_names  # noqa: E402

os.environ.setdefault("MPLBACKEND", "Agg")

project = "intermittent-mas"
author = "the intermittent-mas developers"
copyright = "2026, the intermittent-mas developers"
release = _version("intermittent-mas")
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",
    "_ext.env_pages",
    "_ext.api_names",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = [
    "_build", "Thumbs.db", ".DS_Store",
    # data the pages link to, not pages: benchmark logs, evaluation folders, shipped models
    "bench-*", "eval-*", "models", "gallery/*.ipynb", "gallery/*.py", "gallery/*.md5",
    "gallery/*.zip", "gallery/*.json",
    "environments/_generated",  # included by the environment pages, not pages of their own
]

# -- MyST ------------------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 4

# -- autodoc ---------------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
# each module's constants and type aliases, for the module template (docs/_ext/api_names.py)
autosummary_context = {"public_data": api_names.all_public_data(
    ("intermittent_env", "policies", "training"))}
autodoc_inherit_docstrings = False  # Gymnasium's own docstrings are theirs to render
templates_path = ["_templates"]  # the module template says what autodoc documents
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
napoleon_google_docstring = True
napoleon_numpy_docstring = True
napoleon_use_ivar = True  # a dataclass's "Attributes:" section, not a second description

# -- nitpicky cross-references ------------------------------------------------------------
# The build machines reach only package registries, so intersphinx cannot fetch other
# projects' inventories: references into numpy, gymnasium, pettingzoo, SB3, torch, cvxpy,
# highspy, matplotlib, ray and the standard library's typing internals are left unresolved
# on purpose (they render as code). Every reference into this project must resolve.
nitpicky = True
_EXTERNAL = (
    r"(np|numpy|numpy\.typing|npt|gym|gymnasium|pettingzoo|stable_baselines3|sb3_contrib|"
    r"torch|cvxpy|cp|highspy|matplotlib|ray|yaml|numba|scipy|argparse|collections|"
    r"concurrent|contextlib|pathlib|os|typing|types|enum|dataclasses|logging|io|abc|"
    r"threading|multiprocessing)(\..*)?"
)
nitpick_ignore_regex = [
    (r"py:.*", _EXTERNAL),
    (r"py:.*", r"(.*\.)?_[A-Za-z]\w*"),  # private names in signatures stay unlinked
    # other libraries' and typing's names as they appear in signatures and numpy docstrings
    (r"py:.*", r"(nn\..*|spaces\..*|ObsType|ActType|AutoresetMode|optional.*|NDArray|"
               r"ArrayLike|Path|Any|Callable|Iterator|Iterable|Sequence|Mapping|"
               r"Literal|Protocol|TypeAlias|Self|Generator|ModuleType|Namespace|"
               r"ParallelEnv|AECEnv|VecEnv|VecEnvWrapper|BaseCallback|Env|VectorEnv|"
               r"Space|Box|MultiDiscrete|Discrete|Axes|Figure|ndarray|float64|"
               r"int64|bool_|float32|dtype|PCG64|Logger|Thread|Future|"
               r"array|array-like|callable)"),
    (r"py:class", r"(int|float|str|bool|bytes|dict|list|tuple|set|frozenset|object|"
                  r"type|None|complex|slice|Exception|ValueError|RuntimeError|Warning|"
                  r"UserWarning)"),
]

# -- sphinx-gallery: the examples, executed at every build -------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "gallery",
    "filename_pattern": r"/\d\d_",  # every numbered example runs
    "abort_on_example_error": True,
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
}

# -- HTML ------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"intermittent-mas {release}"
html_static_path = ["_static"]
html_theme_options = {"navigation_with_keys": True}
