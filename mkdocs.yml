# The documentation site: `mkdocs build --strict` (tests/test_docs.py builds it in the test
# command, so a broken link or a missing API reference fails `python3 dev.py test`).
site_name: rr-toolkit
site_description: >-
  Velocity-level redundancy resolution on robot arms with uncertain kinematics: the chapter's
  adaptive RNN and discrete QP solvers compared through one interface.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Robots and URDFs: guide/robots.md
      - Tasks: guide/tasks.md
      - Solvers and the timing contract: guide/solvers.md
      - The closed loop: guide/closed-loop.md
      - Plants: guide/plants.md
      - Adaptation: guide/adaptation.md
      - Studies: guide/studies.md
      - Plugins (third-party solvers): plugins.md
      - Errors and exit codes: guide/errors.md
  - Contributing:
      - Adding a robot, solver, trajectory or study: contributing.md
      - Writing a study: studies.md
      - Architecture (the layers): guide/architecture.md
  - Benchmarks: benchmarks.md
  - API reference:
      - Overview: api/index.md
      - Robots and kinematics: api/robots.md
      - The QP and its result: api/qp.md
      - Solvers: api/solvers.md
      - The closed loop: api/loop.md
      - Errors: api/errors.md
      - Extending: api/extending.md
  - Changelog: changelog.md

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [!relative $config_dir]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # '.' (relative to this file) finds solvers/ as the package 'solvers': griffe reads
          # only the top-level entry of the editable install's package-dir mapping.
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            heading_level: 2
