site_name: linkage_micp
site_description: Globally optimal joint search of topology and geometry for planar linkages
repo_url: https://github.com/linkage-micp/linkage_micp
strict: true
exclude_docs: |
  griffe_roles.py

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - User guide: user-guide.md
  - Tutorials:
      - First synthesis: tutorials/01_first_synthesis.py
      - Design constraints: tutorials/02_design_constraints.py
      - A block of your own: tutorials/03_custom_block.py
      - Several answers: tutorials/04_several_answers.py
      - Reading a certificate: tutorials/05_reading_a_certificate.py
  - Targets without timing: timing.md
  - Scaling out: scaling.md
  - Architecture: architecture.md
  - API reference:
      - api/index.md
      - Synthesis: api/synthesis.md
      - Mechanisms: api/mechanisms.md
      - Targets and figures: api/targets.md
      - The MICP: api/micp.md
      - Engines: api/engines.md
      - Scale-out: api/scale-out.md
      - Errors: api/errors.md

markdown_extensions:
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocs-jupyter:
      include: ["tutorials/*.py"]
      execute: true
      allow_errors: false
      include_source: true
      cache: false
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              - docs/griffe_roles.py:SphinxRolesToCode
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 3
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
