site_name: EventTransAct
site_description: Action and gesture recognition from event cameras with a video transformer, on PyTorch Lightning
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/
  __pycache__/

theme:
  name: material
  font: false            # no web fonts fetched when a page is viewed
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/weather-night, name: dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/weather-sunny, name: light mode}

hooks:
  - docs/hooks/api_pages.py
  - docs/hooks/repo_files.py
  - docs/hooks/cli_reference.py
  - docs/hooks/more_pages.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options:     # grouped arguments (`a, b: ...`) are written as prose here
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_signature_annotations: true

validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your own recordings: own-recordings.md
  - Data sets: datasets.md
  - Any tonic data set: tonic.md
  - Training: training.md
  - Evaluation: evaluation.md
  - Streaming and export: streaming.md
  - Live cameras and streams: live.md
  - Command line: cli.md
  - Architecture: architecture.md
  - Reliability: reliability.md
  - What a config may do: trust.md
  - Benchmarks: benchmarks.md
  - Results:
      - N-MNIST: results/nmnist.md
      - DVS128 recordings: results/dvs128.md
      - L_EC: results/lec.md
      - Accuracy vs latency: results/accuracy-latency.md
      - Speed: results/speed.md
      - The paper's protocols: results/protocols.md
      - Reader fuzzing: results/fuzzing.md
  - API reference:
      - eventtransact.events: api/events.md
      - eventtransact.events.io: api/io.md
      - eventtransact.data: api/data.md
      - eventtransact.models: api/models.md
      - eventtransact.training: api/training.md
      - eventtransact.deploy: api/deploy.md
      - eventtransact.streaming: api/streaming.md
      - eventtransact.viz: api/viz.md
      - eventtransact.commands: api/commands.md
