"""The page kinds by family: entry, intros and surveys, the step, endings (app.study.registry)."""
