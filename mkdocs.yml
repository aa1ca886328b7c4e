site_name: ocframe
site_description: Optimal control of planar multibody movement, gymnastic skills first (SymPy -> Pyomo -> cyipopt)
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [".", "plugins"]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            heading_level: 2

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Using ocframe:
      - Command line: cli.md
      - The HTML report: report.md
      - ocframe in a notebook: notebook.md
      - Model files: models.md
      - Problem files: problems.md
      - Collocation schemes: collocation.md
      - Parameter sweeps: sweeps.md
      - Posing a new skill: skills.md
      - Multi-phase skills: phases.md
      - Tracking a recorded movement: tracking.md
  - The handstand:
      - The problem: handstand-problem.md
      - Beside the paper: handstand.md
      - Bang-off-bang and the PMP: pmp.md
  - Other skills:
      - Giant circle: giant-circle.md
      - Back somersault: somersault.md
      - Flyaway dismount: flyaway.md
      - Back tuck: back-tuck.md
  - Gallery: gallery.md
  - Extending:
      - Plugins: plugins.md
      - How ocframe is laid out: architecture.md
  - Benchmarks: benchmarks.md
  - API reference:
      - ocframe: api.md
      - ocframe.plugin (plugin authors): api-protocols.md
      - ocframe.transcription.assembly: api-transcription.md
      - ocframe.transcription.spline: api-spline.md
      - ocframe.model.physics: api-physics.md
      - ocframe.solver.phases: api-phases.md
      - ocframe.analysis.pmp: api-pmp.md
      - ocframe.problem.records: api-records.md
