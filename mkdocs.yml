# The API reference: `pip install ".[docs]" && mkdocs build --strict` (.ci/run builds it).
# Docstrings of the public API are in Google style (Args:/Returns:/Raises:/Attributes:);
# the measurements and figures live in docs/*.md, not in docstrings.
site_name: tbsjax
site_description: Differentiable JAX simulator of a crank-slider with a clearance TBS joint
repo_url: ""
# only the reference is the site; the other docs/ files stay plain markdown read as files
docs_dir: docs/api
theme:
  name: readthedocs
nav:
  - Overview: index.md
  - Configure and errors: configure.md
  - Parameters and scene: params.md
  - Simulate: simulate.md
  - Sweeps: sweep.md
  - Periodic orbits: periodic.md
  - Model: model.md
  - Solve: solve.md
  - Files and figures: io.md
  - Command line: cli.md
  - Identify: identify.md
# a public name without an entry on these pages fails the build (docs/api_faces.py)
hooks:
  - docs/api_faces.py
plugins:
  - search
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
  - toc:
      permalink: true
