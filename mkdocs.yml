site_name: DriveMRP
site_description: Synthesize high-risk ego trajectories, render them for vision-language models, fine-tune and evaluate motion-risk prediction.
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
  palette:
    - scheme: default
      primary: indigo
extra_css:
  - stylesheets/extra.css
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details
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
  - Get started: getting-started.md
  - User guide:
      - Datasets: datasets.md
      - Risk rules and labels: risk-rules.md
      - Scoring planner trajectories: scoring.md
      - Training: training.md
      - Prediction: prediction.md
      - Evaluation: evaluation.md
      - Review: review.md
      - Running on a cluster: cluster.md
      - The GPU check: gpu-check.md
  - Reference:
      - Command line: reference/cli.md
      - Configs: reference/configs.md
      - Scene files: scene-format.md
      - Candidate trajectories: candidate-format.md
      - Dataset folder and predictions: reference/dataset-format.md
      - Review API: review-api.md
  - Design:
      - Architecture: design.md
      - nuPlan format: nuplan-format.md
  - Benchmarks: benchmarks.md
  - Lab notes: lab-notes.md
