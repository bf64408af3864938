# The documentation site: `make docs` builds it into site/ (mkdocs build --strict).
# Offline: no plugin fetches anything (no fonts, no inventories, no social cards).
site_name: symfdi
site_description: Design state observers and fault-detection observers from symbolic plant models
docs_dir: docs
site_dir: site
strict: true

# Every link between the pages is checked, anchors included (warnings fail).
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - The spec file: spec.md
  - The scenario: scenario.md
  - Fault diagnosis: diagnosis.md
  - Sweeps: sweep.md
  - Gain scheduling: scheduling.md
  - The command line: cli.md
  - The design file: design-file.md
  - Python API: api.md
  - Reproduction ledger: reproduction.md
  - References: references.md

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight:
      use_pygments: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
