"""The appendix parameter table is written once: a study file's [learning] table has exactly the
learner's settings (but the per-condition implication) with the learner's defaults."""

from __future__ import annotations

import dataclasses

from app.learning.learner import LearnerConfig
from app.study.config import LearningSpec


def test_a_study_files_learning_table_is_the_learners_settings_and_defaults():
    learner = {f.name: f.default for f in dataclasses.fields(LearnerConfig)}
    assert learner.pop("implication") == "fixed"  # a condition's, not the table's
    assert {k: v.default for k, v in LearningSpec.model_fields.items()} == learner
    assert LearnerConfig.from_dict(LearningSpec().model_dump()) == LearnerConfig()
