"""Sphinx configuration of the twomass documentation (``make docs``)."""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

import twomass  # noqa: E402

project = "twomass"
author = "the twomass developers"
release = version = twomass.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",
]

# the notebooks are rendered as executed by scripts/run_notebooks.py (make docs), not re-run here
nb_execution_mode = "off"
nb_merge_streams = True
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}

autosummary_generate = True
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "pydata_sphinx_theme"
html_title = f"twomass {version}"
html_theme_options = {"navigation_with_keys": False}
suppress_warnings = ["mystnb.unknown_mime_type"]
