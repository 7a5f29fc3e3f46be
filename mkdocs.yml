site_name: robocosim
site_description: FMI co-simulation of electrically driven robot arms under robust task-space voltage control
docs_dir: docs
theme:
  name: readthedocs
strict: true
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
  - Using it:
      - Installing: install.md
      - Running: running.md
      - Python API: python-api.md
  - Describing a case:
      - Scenarios and systems: scenarios.md
      - Scenario format: scenario-format.md
      - "SSP: the SSD elements read": ssp.md
      - FMI and SSP support: fmi-ssp.md
      - Vendor swaps: vendor-swaps.md
  - Studies:
      - Communication-step sweep: studies/sweep.md
      - Stability margin: studies/margin.md
      - Implicit and ECCO coupling: studies/coupling.md
      - Robustness: studies/robustness.md
  - Inside:
      - Controllers: controllers.md
      - The FMUs: fmus.md
      - Physics notes: physics.md
      - Architecture: architecture.md
      - Layout: layout.md
      - Dependencies: dependencies.md
  - Measured:
      - Reproducing Section 5: reproduce.md
      - Speed: speed.md
      - Mistakes tried: mistakes.md
      - Failing runs: failures.md
      - Verdicts: verdicts.md
