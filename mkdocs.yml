# The user's guide: `mkdocs build --strict` (tests/test_docs.py builds it so in the test suite) or
# `mkdocs serve` to read it at http://127.0.0.1:8000.
site_name: ballscrew-cosim
site_description: FMI 2.0 co-simulation of a ball-screw drive with reset-integrator stick-slip friction
docs_dir: docs
theme:
  name: mkdocs
  navigation_depth: 3
exclude_docs: |
  /_hooks/
hooks:
  - docs/_hooks/api_sources.py
  - docs/_hooks/sphinx_roles.py
nav:
  - Home: index.md
  - The model: model.md
  - The FMUs: fmus.md
  - The co-simulation master: master.md
  - "Accuracy: the two stepping modes": accuracy.md
  - The command line: command-line.md
  - Using the FMUs in other tools: other-tools.md
  - Reproducing the paper: paper.md
  - Reading notes on the paper: paper-notes.md
  - Sweeps on Dask: sweeps.md
  - Performance: performance.md
  - Examples: examples.md
  - Testing and contributing: testing.md
  - API reference: api.md
# Every internal link and anchor checked: a warning, and so a failure of `--strict`.
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
  - admonition
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            # dataclasses first: spec_signature reads the __init__ it makes (docs/_hooks/spec_signature.py)
            extensions:
              - dataclasses
              - !relative $config_dir/docs/_hooks/spec_signature.py
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 3
            members_order: source
            show_signature_annotations: true
            separate_signature: true
