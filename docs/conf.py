"""Sphinx configuration of the stella-bench documentation (``make docs``).

Sphinx with the pydata theme, as scikit-image and photutils build theirs: the pages are Markdown
(MyST), the API reference comes from the numpy docstrings (autodoc and napoleon), and the
reference pages of the command line, the registries and the committed leaderboards are written
from the code and the boards at each build (``_ext/stella_reference.py``), so they cannot drift.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

from stella_bench import __version__  # noqa: E402

project = "stella-bench"
author = "stella-bench developers"
copyright = "stella-bench developers"
version = release = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "stella_reference",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "README.md"]
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the numpy docstrings state shapes and units
napoleon_google_docstring = False
napoleon_numpy_docstring = True

html_theme = "pydata_sphinx_theme"
html_title = f"stella-bench {release}"
html_static_path = ["_static", "_generated/static"]  # the latter: sortable.js, written at build
html_css_files = ["boards.css"]
html_js_files = ["sortable.js"]
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
