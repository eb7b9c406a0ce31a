site_name: jaxauv
site_description: A differentiable JAX simulator of an underactuated AUV following a 3D path under fuzzy self-tuning PID control.
repo_name: jaxauv
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode

markdown_extensions:
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: "¤"
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.arithmatex:
      generic: true

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

hooks:
  - docs/_hooks/scenario_reference.py

plugins:
  - search
  # Notebooks are shown with the outputs they were committed with; nothing is run here.
  - mkdocs-jupyter:
      execute: false
      include: ["*.ipynb"]
      include_source: true
      cache: false
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/_griffe/jit_docstrings.py:JitDocstrings
            filters: ["!^_"]
            docstring_style: google
            # Docstrings name several parameters on one line ("e, ec: ...") and type them in
            # the signature only; the parser's warnings about that are not errors of the docs.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
              warnings: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            heading_level: 3
            merge_init_into_class: true
            show_if_no_docstring: false

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The model: model.md
  - Scenario files: scenario-file.md
  - Monte Carlo studies: monte-carlo.md
  - Tuning: tuning.md
  - Calibration: calibration.md
  - Reproducing the paper: reproduction.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Architecture: architecture.md
  - Notebooks:
      - Quick start: notebooks/quickstart.ipynb
      - Your own path, vehicle and controller: notebooks/custom_path.ipynb
      - Batched gradients and sensitivities: notebooks/gradients.ipynb
      - Tuning: notebooks/tuning.ipynb
      - Calibration: notebooks/calibration.ipynb
      - Monte Carlo robustness study: notebooks/montecarlo.ipynb
  - API reference:
      - jaxauv: api/jaxauv.md
      - optimize: api/optimize.md
      - jaxauv_cli: api/jaxauv_cli.md

# docs/results is a link to experiments/results: the committed figures and the generated
# report are shown as they are, never copied.
not_in_nav: |
  /results/
exclude_docs: |
  /results/**/*.json
  /results/**/*.toml
  /results/**/*.log
  /_griffe/
  /_hooks/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
