# Documentation site of mobman_pin (MkDocs + Material + mkdocstrings).
#   pip install -e ".[docs]"
#   mkdocs build --strict        # -> site/ (open site/index.html, works offline from file://)
#   mkdocs serve                 # live preview on http://127.0.0.1:8000
# Nothing is fetched from the network at build or view time: no web fonts, no CDN scripts,
# no object inventories; equations are plain Unicode text.
site_name: mobman_pin
site_description: >-
  Dynamics and control of nonholonomic mobile manipulators on Pinocchio: a reproduction of
  "A Fuzzy Backstepping Control of a Mobile Manipulator with Torque Limits Avoidance".
docs_dir: docs
site_dir: site
# Plain .html links, so that the built site opens from file:// as well as from a server.
use_directory_urls: false
strict: true

validation:
  nav:
    omitted_files: info
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

# Working notes of the developers; kept in the repository, not part of the site's navigation.
exclude_docs: |
  /griffe_rst.py

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The model: model.md
  - The controllers: controllers.md
  - The fuzzy controller in detail: fuzzy-controller.md
  - Reproduction: reproduction.md
  - Performance: performance.md
  - Studies: studies.md
  - CLI: cli.md
  - HTML animations: animation.md
  - API reference:
      - Overview: api.md
      - mobman_pin.robot: api/robot.md
      - mobman_pin.robots: api/robots.md
      - mobman_pin.constraints: api/constraints.md
      - mobman_pin.redundancy: api/redundancy.md
      - mobman_pin.control.fuzzy: api/fuzzy.md
      - mobman_pin.control.backstepping: api/backstepping.md
      - mobman_pin.control.task_space: api/task_space.md
      - mobman_pin.control.controller: api/controller.md
      - mobman_pin.limits: api/limits.md
      - mobman_pin.scenario: api/scenario.md
      - mobman_pin.simulation: api/simulation.md
      - mobman_pin.trajectory: api/trajectory.md
      - mobman_pin.plots: api/plots.md
      - mobman_pin.viz: api/viz.md
      - mobman_pin.reproduce: api/reproduce.md
      - mobman_pin.sweep: api/sweep.md
      - mobman_pin.errors: api/errors.md

theme:
  name: material
  # No Google Fonts: the system fonts are used, so nothing is loaded from the network.
  font: false
  language: en
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      primary: indigo
      accent: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      primary: indigo
      accent: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode
  features:
    - content.code.copy
    - navigation.top
    - navigation.footer
    - navigation.indexes
    - toc.follow
    - search.highlight

plugins:
  # Search works when the site is served (mkdocs serve, any web server). Material's "offline"
  # plugin would make it work from file:// too, but it loads a shim from a CDN: not used.
  - search
  # Runs the Python blocks marked exec="on" at build time (docs/cli.md, docs/api.md): the CLI
  # reference and the list of the public API are generated from the code, never copied.
  - markdown-exec
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # "#: comment" lines above (or after) an assignment document module constants.
            extensions:
              - griffe_sphinx
              - docs/griffe_rst.py:RstToMarkdown
            docstring_style: google
            docstring_section_style: table
            members_order: source
            filters: ["!^_[^_]"]   # public names and documented dunders (__call__)
            show_root_heading: true
            show_root_full_path: true
            show_root_toc_entry: true
            heading_level: 1
            show_source: false
            show_bases: true
            show_signature_annotations: true
            separate_signature: true
            # false: defaults print as written (BacksteppingGains.k1), not shortened to "k1"
            signature_crossrefs: false
            merge_init_into_class: true
            show_if_no_docstring: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_labels: true
            summary: true

markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - def_list
  - footnotes
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: false
  - pymdownx.inlinehilite
  - pymdownx.superfences
