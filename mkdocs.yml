site_name: gridmpc
site_description: Grid-based stochastic + failsafe MPC for highway driving on highway-env, with an RL benchmark
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.highlight
  - pymdownx.superfences
validation:
  links:
    anchors: warn
nav:
  - Home: index.md
  - Environment:
      - The environment: environment.md
      - Scenario language: scenario_language.md
      - highway-env's traffic: stock.md
  - Grids: grids.md
  - Planner: planner.md
  - Benchmark: benchmark.md
  - Safety:
      - Safety: safety.md
      - How the failsafe got here: safety_history.md
  - RL baselines: rl.md
  - Results:
      - Results: results.md
      - Speed: speed.md
      - Planner time: results/planner_time.md
      - Planner time, second run: results/planner_time_run2.md
      - Hard traffic before the failsafe work: hard_traffic.md
      - Hard traffic before the failsafe work, causes: hard_traffic_causes.md
      - Safety campaign: safety_campaign.md
      - Safety campaign, unruly TVs: safety_campaign_unruly.md
      - Development screen: results/dev_screen_901000.md
  - Architecture: architecture.md
  - Changelog: changelog.md
