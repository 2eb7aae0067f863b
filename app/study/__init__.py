"""The study server's service layer: configs, assignment, the page flow, learner updates."""
