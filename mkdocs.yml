# The handbook: `pip install -e ".[docs]"`, then `mkdocs serve` (live) or `mkdocs build --strict` (CI).
# docs/reference/*.md are generated from the code at build time (docs/hooks/reference.py), not stored.
site_name: hopsweep
site_description: Design sweeps and optimisation of a one-legged tripod hopping robot in MuJoCo MJX
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/
  reproduce.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

hooks:
  - docs/hooks/reference.py

extra_css:
  - stylesheets/reference.css

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            heading_level: 3
            members_order: source
            show_signature_annotations: true
            separate_signature: true

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Guide:
      - Configs: guide/configs.md
      - Design spaces: guide/design-spaces.md
      - Constraints and objectives: guide/constraints-objectives.md
      - Scenarios: guide/scenarios.md
      - Search methods: guide/search.md
      - Running on a cluster: guide/cluster.md
      - Results and reports: guide/results-reports.md
      - 3D control: guide/control-3d.md
      - Python API: guide/python-api.md
  - The model:
      - Physics: model/physics.md
      - Engines: model/engines.md
      - The DC motor: model/dc-motor.md
      - Friction: model/friction.md
      - The timestep rule: model/timestep.md
      - Known limits: model/limits.md
  - Findings:
      - The pitch problem: findings/pitch-problem.md
      - 3D hopping: findings/3d-hopping.md
  - Performance: performance.md
  - Reference:
      - Config keys: reference/config.md
      - Design fields: reference/design.md
      - Results columns: reference/columns.md
      - Command line: reference/cli.md
