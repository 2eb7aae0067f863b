"""Display names of the implication methods, shared by the CLI tables, plots and the report."""

from __future__ import annotations

# Method key -> the paper's name; this order is the one `implied simulate --help` lists.
NAMES = {
    "human": "Human",
    "implied": "IMPLIED",
    "fixed": "Fixed-Rule",
    "no_prior": "No-Prior",
    "implied_knn": "IMPLIED-KNN",
    "llm": "LLM",
    "llm_h": "LLM-H",
    "llm_b": "LLM-B",
    "llm_hb": "LLM-HB",
}
