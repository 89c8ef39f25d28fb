site_name: quad3dof
site_description: MuJoCo digital twin of a 3-DoF gimballed quadrotor test rig
docs_dir: docs
theme:
  name: readthedocs
markdown_extensions:
  - tables
  - toc:
      permalink: true
nav:
  - Overview: index.md
  - Install: install.md
  - Architecture: architecture.md
  - Command line: cli.md
  - Controllers: controllers.md
  - Scenarios: scenarios.md
  - Identification: identification.md
  - Tuning: tuning.md
  - Faults: faults.md
  - Embedded: embedded.md
  - Reliability: reliability.md
  - Verified numbers: verified.md
  - Disagreements: disagreements.md
  - Performance: performance.md
  - Cluster: cluster.md
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
