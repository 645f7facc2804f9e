"""The paper's case study: its printed targets, the report setting a study beside them, the bridge-only wave-passage check."""
