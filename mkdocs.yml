# The documentation site: the pages of docs/ and the API reference from the docstrings.
# Build: .venv/bin/mkdocs build --strict (make test builds it too, tests/test_docs_site.py).
site_name: Shape Grading
site_description: Regenerate the Shape Grading dataset, collect human judgments, and rank 3D shape metrics against people.
docs_dir: docs
site_dir: out/site
theme:
  name: readthedocs
  navigation_depth: 2
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - tables
  - toc:
      permalink: true
      # GitHub's anchors, so that one link works on GitHub and on the site
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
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
            show_root_full_path: true
            heading_level: 2
            members_order: source
            separate_signature: true
            show_signature_annotations: true
nav:
  - Home: README.md
  - Method:
      - SAUCD: saucd.md
      - "SAUCD: conventions and variants": saucd-conventions.md
      - The other metrics: metrics.md
      - Distortions: distortions.md
      - Swiss tournament and human scores: tournament.md
      - The report: report.md
      - Pairwise analysis: pairwise.md
  - Using the toolkit:
      - Running the pipeline: pipeline.md
      - Scoring your own meshes: compare.md
      - Benchmarking your own metric: your-metric.md
      - Human-rated datasets: human-rated-datasets.md
      - Running a study online: running-a-study.md
      - SAUCD as a training loss: training-loss.md
      - Dataset quality: dataset-quality.md
  - Files:
      - How the code is laid out: architecture.md
      - File formats: formats.md
      - Performance: performance.md
  - API reference:
      - Overview: api/README.md
      - shape_grading.compare: api/compare.md
      - Metrics: api/metrics.md
      - Distortions: api/distortions.md
      - Scores and correlations: api/scores.md
