# The documentation site: `make docs` builds it into site/ (strict: a broken link, anchor or
# API reference fails the build; `make test` runs it too). Preview with `.venv/bin/mkdocs serve`.
site_name: DemoBridge
site_description: >-
  Human hand demonstrations to physics-validated Franka Panda trajectories, as
  Gymnasium/MuJoCo environments and LeRobot datasets.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - The pipeline:
      - Perception: perception.md
      - Retargeting: retargeting.md
      - Export to LeRobot: export.md
      - Train and evaluate a policy: training.md
  - Environments:
      - Environments: environments.md
      - Scene specs and demonstrations: scenes-and-demos.md
      - Scene spec format: scene_spec.md
      - Demonstration file format: demo_format.md
  - Planner and benchmarks:
      - Motion planner: planner.md
      - Benchmarks: benchmarks.md
  - Many demonstrations:
      - Store, Ray and augmentation: engine.md
      - The web UI: ui.md
  - Reference:
      - Bad input and limits: hardening.md
      - Layout: layout.md
      - Tests: tests.md
      - API reference: api.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            members_order: source
            heading_level: 3
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
