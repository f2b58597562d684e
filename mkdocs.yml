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
      - The failsafe campaign (seeds 4000-4999): failsafe_campaign.md
      - How the failsafe got here: safety_history.md
  - RL baselines: rl.md
  - Results:
      - Results: results.md
      - Speed: speed.md
      - Planner time: results/planner_time.md
      - Hard traffic before the failsafe work: hard_traffic.md
      - Hard traffic before the failsafe work, causes: hard_traffic_causes.md
      - Safety campaign: safety_campaign.md
      - Safety campaign, unruly TVs: safety_campaign_unruly.md
      - Development screen, in-lane failsafe reused: results/dev_screen_914000.md
      - Development screen, reused, on seeds 913000: results/dev_screen_913000_reused.md
      - Development screen, after the campaign: results/dev_screen_913000.md
      - Development screen: results/dev_screen_911000.md
      - Hit from behind, development seeds: results/dev_rear_900200.md
      - Hit from behind, causes: results/rear_end_causes_900200.md
      - Certificate lost, causes (rl_hard seeds 11000-11099): results/certificate_lost_causes_11000.md
      - Development screen, earlier: results/dev_screen_901000.md
      - Price of the last failsafe additions: results/rear_phantoms_thesis.md
      - Price, realistic bounds: results/rear_phantoms_realistic.md
      - Failsafe run on seeds 3000-3999 (stopped): results/failsafe_3000_partial.md
  - Architecture: architecture.md
  - Changelog: changelog.md
