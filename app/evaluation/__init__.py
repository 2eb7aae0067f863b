"""Offline evaluation of implication models on recorded sessions (paper section 5.1, appendix).

Modules: `traces` (one participant × task as feedback sets), `sources` (DB, export, simulated
cohort), `lopo` (leave-one-participant-out hyperparameters), `curves` (one replay), `run` (the
whole evaluation, joblib-parallel), `stats` (mean ± SE, MixedLM), `plots`, `report`,
`methods` (display names).
"""
