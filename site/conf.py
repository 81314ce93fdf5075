"""The course as a website: Sphinx with myst-nb, the stack Jupyter Book builds on, so that every notebook is a page
with its committed outputs (never re-executed here), every docs page and the README are pages, and the CLI
reference is generated from the argparse parser itself (sphinx-argparse). Built from the repository root:
sphinx-build -W -b html -c site . build/site (the README's command)."""

project = "lambert-tutorial"
author = "the lambert-tutorial maintainers"
extensions = ["myst_nb", "sphinxarg.ext"]
root_doc = "site/index"
include_patterns = ["site/**", "docs/**", "notebooks/*.ipynb", "README.md"]
exclude_patterns = ["build", "**/.ipynb_checkpoints"]
nb_execution_mode = "off"  # the committed outputs, as they were executed on the shipped runs
nb_output_stderr = "remove"  # progress bars' frames, not lesson content
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 4  # links such as README.md#presets
html_theme = "sphinx_book_theme"
html_title = "lambert-tutorial"
html_theme_options = {"repository_url": "", "use_repository_button": False, "show_toc_level": 2}
html_extra_path = ["_extra"]  # index.html at the top of the site, pointing at the start page
