"""Sphinx configuration of the rodocp documentation (built strictly by tests/test_docs.py)."""

import rodocp

project = "rodocp"
author = "the rodocp developers"
copyright = "2026, the rodocp developers"
release = version = rodocp.__version__

extensions = [
    "myst_nb",  # Markdown pages (MyST) and the notebooks, rendered with their stored outputs
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
]
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
nb_execution_mode = "off"  # the committed notebooks carry their outputs (tests keep them fresh)

# every cross-reference must resolve; only names of other projects are exempt
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(np|numpy|ca|casadi|zarr|dask|distributed|rr|rerun|control|scipy|plt|"
               r"matplotlib|argparse|pathlib|collections|typing|concurrent|multiprocessing|"
               r"tqdm|enum|os)(\..*)?"),
    (r"py:.*", r"(Path|Any|Callable|Iterable|Iterator|Mapping|Sequence|Literal|TypeVar|T|"
               r"ndarray|ArrayLike|optional|callable|array|array_like|SX|MX|DM|Function|"
               r"StateSpace|Figure|rodocp\.progress\.T)"),
    (r"py:class", r".*\[.*"),  # pieces of generic annotations (dict[str, ...]) in signatures
]
autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
numpydoc_show_class_members = False
numpydoc_xref_param_type = False

html_theme = "pydata_sphinx_theme"  # as PyBaMM, NumPy, SciPy: search, sidebars, dark mode
html_title = f"rodocp {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
    "navbar_end": ["theme-switcher", "navbar-icon-links"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version", "theme-version"],
}
html_context = {"default_mode": "auto"}


def _resolve_reexported(app, env, node, contnode):
    """Resolve ``rodocp.control.LinearMPC`` (a re-export) to where the object is documented
    (``rodocp.control.linear_mpc.LinearMPC``)."""
    import importlib

    target = node.get("reftarget", "")
    if node.get("refdomain") != "py" or not target.startswith("rodocp"):
        return None
    module, _, name = target.rpartition(".")
    try:
        obj = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError):
        return None
    canonical = (f"{obj.__name__}" if hasattr(obj, "__path__") or type(obj).__name__ == "module"
                 else f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', '')}")
    if canonical == target:
        return None
    domain = env.get_domain("py")
    return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], canonical,
                               node, contnode)


def setup(app):
    app.connect("missing-reference", _resolve_reexported)
