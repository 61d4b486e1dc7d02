# The site: guides, tutorials and the API reference in one (`pip install -e ".[docs]" &&
# mkdocs build --strict`; .ci/run builds it). The tutorials are jupytext scripts
# (docs/tutorials/*.py) that mkdocs-jupyter executes at every build: a failing cell fails
# it. Docstrings of the public API are in Google style (Args:/Returns:/Raises:/Attributes:);
# the measurements and figures live on the guide pages, not in docstrings.
site_name: tbsjax
site_description: Differentiable JAX simulator of a crank-slider with a clearance TBS joint, and K/mu identification
repo_url: ""
docs_dir: docs
# the API coverage hook is a script, not a page; docs/runs/*.txt (benchmark outputs the
# pages cite) are copied as static files
exclude_docs: |
  api_faces.py
  __pycache__/
not_in_nav: |
  paper/claims.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - toc.follow
    - search.suggest
    - search.highlight
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: light mode
extra_css:
  - css/site.css
nav:
  - Home: index.md
  - Tutorials:
      - "Simulate, sweep, find the orbit": tutorials/simulate.py
      - "Identify K and μ from rig records": tutorials/identify.py
  - Guides:
      - "Conventions: the model and its records": conventions.md
      - The model: model.md
      - Effects and scenes: effects.md
      - Accuracy and the solver: accuracy.md
      - Sweeps: sweeps.md
      - Periodic orbits: periodic.md
      - Identify K and μ: identify.md
      - "Identify: models and methods": identify-methods.md
      - "Identify: measurements": identify-measurements.md
      - Hard cases and bad input: stability.md
      - "The paper's claims": paper.md
  - Status and measured figures: status.md
  - Project:
      - Architecture: architecture.md
      - Testing and contributing: testing.md
  - API reference:
      - Overview: api/index.md
      - Configure and errors: api/configure.md
      - Parameters and scene: api/params.md
      - Simulate: api/simulate.md
      - Sweeps: api/sweep.md
      - Periodic orbits: api/periodic.md
      - Model: api/model.md
      - Solve: api/solve.md
      - Files and figures: api/io.md
      - Command line: api/cli.md
      - Identify: api/identify.md
# a public name without an entry on the API pages fails the build (docs/api_faces.py)
hooks:
  - docs/api_faces.py
plugins:
  - search
  - mkdocs-jupyter:
      include: ["tutorials/*.py"]
      execute: true
      allow_errors: false  # a cell that raises fails the build
      cache: false  # execute at every build, never replay a stored run
      include_source: true  # a download link to the script
      ignore_h1_titles: true
      no_prompt: true  # no In [n]: column: more room for the code
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]  # the source tree: tbsjax/ and identify/ (installed as tbsjax.identify)
          options:
            docstring_style: google
            # an Args: entry naming no parameter still fails --strict; a parameter with no
            # annotation (cycles, t_save: traced or Python numbers) does not
            docstring_options:
              warn_missing_types: false
              warn_unknown_params: true
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
  - toc:
      permalink: true
