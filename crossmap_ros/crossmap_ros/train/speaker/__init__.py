"""The speaker phase (`crossmap train --phase speaker`): config (torch-free), training pieces, the run."""
