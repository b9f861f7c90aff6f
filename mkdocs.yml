site_name: acslam-gym
site_description: ACSLAM, FastSLAM and frontier exploration as Gymnasium environments
repo_name: acslam-gym
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
hooks:
  - docs/hooks/api_layout.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [build/api-layout]   # laid out by docs/hooks/api_layout.py
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - 1. SLAM: tutorials/slam.md
      - 2. Exploration: tutorials/exploration.md
      - 3. Learning: tutorials/learning.md
      - 4. Hardware: tutorials/hardware.md
      - 5. RLlib and Ray: tutorials/rllib.md
  - Reference:
      - ACSLAMExplore-v0: reference/envs/ACSLAMExplore-v0.md
      - ACSLAMSensors-v0: reference/envs/ACSLAMSensors-v0.md
      - ACSLAMFrontierChoice-v0: reference/envs/ACSLAMFrontierChoice-v0.md
      - ACSLAMExploreReal-v0: reference/envs/ACSLAMExploreReal-v0.md
      - Maps: reference/maps.md
      - Filters: reference/filters.md
      - Exploration: reference/exploration.md
      - Command line: reference/cli.md
      - API: reference/api.md
  - How the paper was read: paper-reading.md
  - Results: results.md
  - Scaling: scaling.md
  - Developers:
      - Conventions: developer/conventions.md
