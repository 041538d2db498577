site_name: dexvil
site_description: Deep visuomotor policies for the Adroit hand, learned by imitation.
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Getting started: index.md
  - Tutorial, your own task: tutorial.md
  - Tasks, cameras and observations: tasks.md
  - Expert policies: experts.md
  - Demonstrations and datasets: data.md
  - Training: training.md
  - Evaluation and the protocol: protocol.md
  - The paper's experiments:
      - Overview: experiments.md
      - Final sweep (test seeds): results/final/README.md
      - cpu-long sweep: results/cpu-long/README.md
      - Augmentation study: results/augment/README.md
      - All results: results/README.md
  - Robustness: robustness.md
  - Benchmarks:
      - Speed: benchmarks.md
      - Training step: bench_train.md
      - Mutation score: mutation.md
  - Scale-out: scale-out.md
  - Extending: extending.md
  - Architecture: architecture.md
  - API reference: api.md
  - Changelog: changelog.md
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            show_source: false
            docstring_style: google
            members_order: source
