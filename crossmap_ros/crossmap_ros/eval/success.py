"""R2R's success radius: the one definition the metrics, the training filters and the demo share.

Torch- and graph-free, so configs read by the CLI parsers can name it without importing the metrics.
"""

SUCCESS_DISTANCE = 3.0
"""Success threshold in metres for SR, OSR, SDTW and the DTW/CLS normalisers (strict: NE < 3 m)."""
