"""Double back-translation (`crossmap train --phase dbt`): config (torch-free), data decisions, the run."""
