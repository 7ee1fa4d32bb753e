site_name: fusionlab
site_description: Comparative research on inertial motion capture of the human arm
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Comparing filters: comparing-filters.md
  - Scenario files: scenarios.md
  - Joint constraints: joint-constraints.md
  - Real data and BROAD:
      - The BROAD benchmark and recorded files: real-data.md
      - Recording files: recording-format.md
      - Optical motion capture as the reference: optical-reference.md
  - Live MTx sensors:
      - Live readout, emulator and replay: live-and-replay.md
  - Components and plugins: plugins.md
  - Reproducing Zhou & Hu:
      - Claim by claim: reproduction.md
      - "The paper's filter: defaults, tuning, diagnostics": zhou-hu-filter.md
      - Full results of kf_vs_strapdown: results/kf_vs_strapdown.md
  - Speed and benchmarks: performance.md
  - Dependencies: dependencies.md
  - API reference: api.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/griffe_roles.py:SphinxRolesAsCode
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
exclude_docs: |
  griffe_roles.py
  results/*.tex
