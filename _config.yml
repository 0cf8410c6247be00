# Jupyter Book 1 configuration (jupyter-book==1.0.4.post1, Sphinx 7).
# Build:  bash tools/book/build.sh      (fetches the widget JS, builds with -W, scans for CDN URLs)
# Docs:   https://jupyterbook.org/en/stable/customize/config.html
title: "Action-driven Learning of Structured Representations: an executable companion"
author: "the companion's contributors, after the PhD thesis of Rafael A. Rodriguez Sanchez"
copyright: "2025"
logo: ""

# Only pages listed in _toc.yml are built; everything below is never even scanned.
only_build_toc_files: true
exclude_patterns:
  - _build
  - .venv
  - .git
  - .ci
  - .github
  - .pytest_cache
  - .ruff_cache
  - .hypothesis
  - .nbmake
  - "**.ipynb_checkpoints"
  - "**/node_modules"
  - node_modules
  - "*.egg-info"
  - build
  - README.md
  - actlib
  - benchmarks
  - data
  - docs
  - tests
  - tools
  - book/_widgets

#######################################################################################
# Execution: chapters are jupytext MyST notebooks (chapters/chNN_*.md); myst-nb runs them
# top to bottom on every build, in their own folder (chapters/), in ACTBOOK_MODE (quick by default).
execute:
  execute_notebooks: force
  timeout: 600            # seconds per cell
  allow_errors: false     # a failing cell fails the build
  raise_on_error: true
  show_tb: true           # print the traceback in the build log when a cell fails
  run_in_temp: false
  stderr_output: show     # stderr (warnings, text progress bars) is shown, never turned into a build warning

#######################################################################################
parse:
  myst_enable_extensions:
    - amsmath
    - colon_fence
    - deflist
    - dollarmath
    - linkify
    - substitution
    - tasklist
  myst_url_schemes: [mailto, http, https]

#######################################################################################
# Citations (sphinxcontrib-bibtex); cite with {cite:p}`key` -> "(Author, Year)" or {cite:t}`key`.
# (bibtex_reference_style and bibtex_default_style are set under sphinx.config below:
#  Jupyter Book 1 does not pass them through from the top level.)
bibtex_bibfiles:
  - book/references.bib

#######################################################################################
html:
  favicon: ""
  use_edit_page_button: false
  use_repository_button: false
  use_issues_button: false
  use_multitoc_numbering: true
  home_page_in_navbar: true
  extra_footer: "Static pages work offline: MathJax and the widget manager are served from this site."
  comments:
    hypothesis: false
    utterances: false

# No launch buttons: Binder/Colab/Thebe would load code from the network.
launch_buttons:
  notebook_interface: jupyterlab
  binderhub_url: ""
  jupyterhub_url: ""
  colab_url: ""
  deepnote_url: ""
  thebe: false

latex:
  latex_engine: xelatex

#######################################################################################
sphinx:
  extra_extensions:
    # MathJax 3 copied into _build/html/_static/mathjax/ and used instead of the CDN.
    - sphinx-mathjax-offline
  local_extensions:
    # registers the round-bracket author-year citation style used below
    actbook_sphinx: tools/book
  config:
    # book/_static: our CSS. book/_widgets/static: written by tools/book/fetch_js.sh (gitignored);
    # its files land in _build/html/_static/widgets/. Kept out of a root _static/ on purpose:
    # Jupyter Book would add every .js found there to every page.
    html_static_path:
      - book/_static
      - book/_widgets/static
    html_css_files:
      - actbook.css
    # Widget JS for pages whose notebook saved widget state: local copies instead of
    # cdnjs/jsdelivr (myst-nb's default). Paths are relative to _static/.
    nb_ipywidgets_js:
      widgets/require.js: {}
      widgets/require-config.js: {}
      widgets/embed-amd.js: {}
    nb_merge_streams: true
    bibtex_reference_style: author_year_round   # (Sutton and Barto, 1998), as in the thesis
    bibtex_default_style: plain                 # list sorted by author, numbered labels [1], [2], ...
    html_show_copyright: true
    myst_heading_anchors: 3
    myst_dmath_double_inline: true
