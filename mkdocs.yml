# Documentation site of mobman_pin (MkDocs + Material + mkdocstrings).
#   pip install -e ".[docs]"
#   mkdocs build --strict        # -> site/ (open site/index.html, works offline from file://)
#   mkdocs serve                 # live preview on http://127.0.0.1:8000
# Nothing is fetched from the network at build or view time: no web fonts, no CDN scripts,
# no object inventories; equations are LaTeX typeset as MathML at build time (docs/hooks/mathml.py).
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
  /hooks/

# LaTeX math ($$ … $$ blocks, \( … \) inline) → MathML when the site is built: offline, no script.
hooks:
  - docs/hooks/mathml.py

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The model: model.md
  - The controllers: controllers.md
  - The fuzzy controller in detail: fuzzy-controller.md
  - Reproduction: reproduction.md
  - Performance: performance.md
  - Studies: studies.md
  - Unknown loads and robustness: robustness.md
  - TIAGo in 3D: tiago.md
  - TIAGo Pro, sideways: tiago_pro.md
  - CLI: cli.md
  - HTML animations: animation.md
  - Architecture: architecture.md
  - A world to work in: world.md
  - Bring your own part or plant: extending.md
  - Your robot, a task for it: your-robot.md
  - API reference:
      - Overview: api.md
      - mobman_pin.model.robot: api/model_robot.md
      - mobman_pin.model.constraints: api/model_constraints.md
      - mobman_pin.model.mecanum: api/model_mecanum.md
      - mobman_pin.model.urdf: api/model_urdf.md
      - mobman_pin.model.robots: api/model_robots.md
      - mobman_pin.model.mount: api/model_mount.md
      - mobman_pin.model.base_urdf: api/model_base_urdf.md
      - mobman_pin.model.robot_base: api/model_robot_base.md
      - mobman_pin.model.registry: api/model_registry.md
      - mobman_pin.model.source: api/model_source.md
      - mobman_pin.model.step_model: api/model_step_model.md
      - mobman_pin.model.bases: api/model_bases.md
      - mobman_pin.model.world: api/model_world.md
      - mobman_pin.model.coordinates: api/model_coordinates.md
      - mobman_pin.model.joint_roles: api/model_joint_roles.md
      - mobman_pin.model.ground: api/model_ground.md
      - mobman_pin.model.mecanum_ground: api/model_mecanum_ground.md
      - mobman_pin.model.terms: api/model_terms.md
      - mobman_pin.model.symbolic: api/model_symbolic.md
      - mobman_pin.control.redundancy: api/control_redundancy.md
      - mobman_pin.control.task_space: api/control_task_space.md
      - mobman_pin.control.fuzzy: api/control_fuzzy.md
      - mobman_pin.control.backstepping: api/control_backstepping.md
      - mobman_pin.control.holonomic: api/control_holonomic.md
      - mobman_pin.control.limits: api/control_limits.md
      - mobman_pin.control.constraint_stack: api/control_constraint_stack.md
      - mobman_pin.control.traction: api/control_traction.md
      - mobman_pin.control.bases: api/control_bases.md
      - mobman_pin.control.self_collision: api/control_self_collision.md
      - mobman_pin.control.world_collision: api/control_world_collision.md
      - mobman_pin.control.collision_pairs: api/control_collision_pairs.md
      - mobman_pin.control.collision_geometry: api/control_collision_geometry.md
      - mobman_pin.control.trajectory: api/control_trajectory.md
      - mobman_pin.control.waypoints: api/control_waypoints.md
      - mobman_pin.control.parts: api/control_parts.md
      - mobman_pin.control.controller: api/control_controller.md
      - mobman_pin.control.observer: api/control_observer.md
      - mobman_pin.sim.scenario: api/sim_scenario.md
      - mobman_pin.sim.configs: api/sim_configs.md
      - mobman_pin.sim.presets: api/sim_presets.md
      - mobman_pin.sim.mjcf_import: api/sim_mjcf_import.md
      - mobman_pin.sim.robot_scenario: api/sim_robot_scenario.md
      - mobman_pin.sim.world_scenarios: api/sim_world_scenarios.md
      - mobman_pin.sim.assembly: api/sim_assembly.md
      - mobman_pin.sim.plant: api/sim_plant.md
      - mobman_pin.sim.perturbations: api/sim_perturbations.md
      - mobman_pin.sim.engine.program: api/sim_engine_program.md
      - mobman_pin.sim.engine.program_cache: api/sim_engine_program_cache.md
      - mobman_pin.sim.engine.first_run: api/sim_engine_first_run.md
      - mobman_pin.sim.engine.compiler: api/sim_engine_compiler.md
      - mobman_pin.sim.engine.loading: api/sim_engine_loading.md
      - mobman_pin.sim.engine.rolled: api/sim_engine_rolled.md
      - mobman_pin.sim.engine.limited_loop: api/sim_engine_limited_loop.md
      - mobman_pin.sim.engine.limit_tracing: api/sim_engine_limit_tracing.md
      - mobman_pin.sim.engine.tracing: api/sim_engine_tracing.md
      - mobman_pin.sim.engine.c_layout: api/sim_engine_c_layout.md
      - mobman_pin.sim.step_record: api/sim_step_record.md
      - mobman_pin.sim.run_recording: api/sim_run_recording.md
      - mobman_pin.sim.compiled_loops: api/sim_compiled_loops.md
      - mobman_pin.sim.simulate: api/sim_simulate.md
      - mobman_pin.sim.mujoco_plant: api/sim_mujoco_plant.md
      - mobman_pin.sim.mujoco_loop: api/sim_mujoco_loop.md
      - mobman_pin.sim.mjcf: api/sim_mjcf.md
      - mobman_pin.sim.result: api/sim_result.md
      - mobman_pin.sim.result_codec: api/sim_result_codec.md
      - mobman_pin.sim.prepare: api/sim_prepare.md
      - mobman_pin.studies.sweeps: api/studies_sweeps.md
      - mobman_pin.studies.builtin: api/studies_builtin.md
      - mobman_pin.studies.robustness: api/studies_robustness.md
      - mobman_pin.studies.executors: api/studies_executors.md
      - mobman_pin.studies.metrics: api/studies_metrics.md
      - mobman_pin.studies.reproduce: api/studies_reproduce.md
      - mobman_pin.studies.runs: api/studies_runs.md
      - mobman_pin.studies.claims: api/studies_claims.md
      - mobman_pin.viz.figures: api/viz_figures.md
      - mobman_pin.viz.html: api/viz_html.md
      - mobman_pin.viz.scene: api/viz_scene.md
      - mobman_pin.viz.page: api/viz_page.md
      - mobman_pin.viz.meshes: api/viz_meshes.md
      - mobman_pin.viz.figure_files: api/viz_figure_files.md
      - mobman_pin.viz.limit_figures: api/viz_limit_figures.md
      - mobman_pin.viz.robustness_figure: api/viz_robustness_figure.md
      - mobman_pin.settings: api/settings.md
      - mobman_pin.version: api/version.md
      - mobman_pin.validation: api/validation.md
      - mobman_pin.files: api/files.md
      - mobman_pin.forked: api/forked.md
      - mobman_pin.progress: api/progress.md
      - mobman_pin.ops: api/ops.md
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
  # docs/examples/*.py shown in a page (docs/extending.md) as they are: the files the tests import
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
