"""Sphinx configuration for dynamlac-torch."""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

project = "dynamlac-torch"
author = "dynamlac-torch developers"
release = "0.1.0"
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.autosummary",
]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
exclude_patterns = ["_build", "results/measurements"]
html_theme = "alabaster"
suppress_warnings = ["autodoc.import_object"]
nitpicky = False
