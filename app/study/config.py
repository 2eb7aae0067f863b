"""A study as data: the TOML file a lab writes, validated by pydantic (``StudyConfig``)."""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from app.domains import DomainError, get_plugin
from app.domains.names import kind_of
from app.learning.implications import LLM_NAMES, get_implication
from app.learning.learner import LearnerConfig
from app.study.file_errors import explain


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class FieldSpec(_Strict):
    """One survey question (demographics, post-study, comparison)."""

    name: str
    label: str
    type: Literal["select", "number", "text"]
    choices: list[str] | None = None
    required: bool = True
    min: float | None = None
    max: float | None = None

    @model_validator(mode="after")
    def _choices_for_select(self) -> FieldSpec:
        if (self.type == "select") != bool(self.choices):
            raise ValueError(f"field {self.name!r}: choices are required exactly for select")
        return self


class QuizItem(_Strict):
    """One comprehension-check question after the instructions (issue 11): wrong answers explain."""

    question: str = Field(min_length=1)
    choices: list[str] = Field(min_length=2)
    correct: str
    explanation: str = Field(min_length=1)  # shown with the question again after a wrong answer

    @model_validator(mode="after")
    def _correct_is_a_choice(self) -> QuizItem:
        if len(set(self.choices)) != len(self.choices):
            raise ValueError(f"quiz {self.question!r}: choices must be different")
        if self.correct not in self.choices:
            raise ValueError(f"quiz {self.question!r}: correct {self.correct!r} is not one of "
                             f"its choices {self.choices}")
        return self


class ConditionSpec(_Strict):
    """An experimental condition: which implication model derives the labels of unchosen actions."""

    name: str
    implication: str
    intro_title: str = ""
    intro_text: str = ""


class TaskSpec(_Strict):
    """A task: a domain played for `episodes` episodes from initial states drawn from a pool."""

    domain: str
    title: str
    episodes: int = Field(ge=1)
    initial_states: list[str]  # the pool, drawn without replacement per participant
    shuffle_states: bool = True
    # the task's own id: needed when two tasks play the same domain (default: the domain)
    id: str | None = Field(default=None, pattern=r"^[A-Za-z0-9_\-]{1,32}$")
    options: list[str] | None = None  # the preference options offered (default: all)

    @property
    def key(self) -> str:
        """What plans, cells and pages name the task by: its id, else its domain."""
        return self.id or self.domain


class PracticeSpec(_Strict):
    """Study B's practice task: fixed preference, used to fit β_imp and β_exp (appendix)."""

    domain: str
    initial_state: str
    title: str
    text: str
    weights: dict[str, float]  # the practice preference by feature name, normalised to unit norm
    preference_text: str = ""  # the practice preference in words, for the task panel
    fit_beta: bool = True


_LEARNER = LearnerConfig()  # its defaults: the appendix parameter table and spec-notes


class LearningSpec(_Strict):
    """The appendix's preference-learning parameter table a study file may set; the numbers are
    written once, as LearnerConfig's defaults (app.learning.learner)."""

    learning_rate: float = _LEARNER.learning_rate
    weight_samples: int = _LEARNER.weight_samples
    max_iteration: int = _LEARNER.max_iteration
    convergence_threshold: float = _LEARNER.convergence_threshold
    beta_R: float = _LEARNER.beta_R
    beta_exp: float = _LEARNER.beta_exp
    beta_imp: float = _LEARNER.beta_imp
    gamma: float = _LEARNER.gamma
    criterion: str = _LEARNER.criterion
    warm_start: bool = _LEARNER.warm_start
    tau: float = _LEARNER.tau
    signal_variance: float = _LEARNER.signal_variance
    bias_variance: float = _LEARNER.bias_variance
    knn_k: int = _LEARNER.knn_k
    mc_samples: int | None = _LEARNER.mc_samples
    use_explicit: bool = _LEARNER.use_explicit
    use_implicit: bool = _LEARNER.use_implicit
    gp_variance: Literal["bernoulli", "latent"] = _LEARNER.gp_variance  # v in λ = 1 − 4v
    gp_scope: Literal["pooled", "collaborator"] = _LEARNER.gp_scope  # GP on all of D or per c


class LabSpec(_Strict):
    """Lab mode (issue 24, docs/lab.md): a robot executes the robot's actions, the operator
    records the participant's, physical buttons give the explicit feedback at any time."""

    accept_keys: list[str] = Field(default=["g", "ArrowUp"], min_length=1)  # green button
    reject_keys: list[str] = Field(default=["r", "ArrowDown"], min_length=1)  # red button
    heartbeat_seconds: float = Field(default=0.5, gt=0, le=5)  # the executor's ping interval
    offline_after_seconds: float = Field(default=1.5, gt=0, le=10)  # silence → "offline"
    lsl_markers: bool = False  # each step event as a Lab Streaming Layer marker (extra [lsl])

    @model_validator(mode="after")
    def _keys_differ(self) -> LabSpec:
        both = sorted(set(self.accept_keys) & set(self.reject_keys))
        if both:
            raise ValueError(f"lab keys {both} are both accept and reject keys")
        return self


PROLIFIC_COMPLETE_URL = "https://app.prolific.com/submissions/complete?cc={code}"
_CODE = r"^[A-Za-z0-9_\-]{1,32}$"


class BonusRule(_Strict):
    """A bonus per completed session: `fixed`, plus `per_minute` beyond `after_minutes`, capped
    at `max` (e.g. to pay for time beyond the advertised duration)."""

    fixed: float = Field(default=0.0, ge=0)
    per_minute: float = Field(default=0.0, ge=0)
    after_minutes: float = Field(default=0.0, ge=0)
    max: float | None = Field(default=None, ge=0)
    currency: str = Field(default="GBP", pattern=r"^[A-Z]{3}$")


class ProlificSpec(_Strict):
    """Recruitment through Prolific: the codes participants return, the expected STUDY_ID."""

    completion_code: str | None = Field(default=None, pattern=_CODE)
    # where a finished participant goes ({code} filled in); default Prolific's completion URL
    completion_redirect: str | None = Field(default=None, pattern=r"^https?://")
    screen_out_code: str | None = Field(default=None, pattern=_CODE)  # consent refused
    study_id: str | None = Field(default=None, max_length=200)  # the expected STUDY_ID
    # PROLIFIC_PID / STUDY_ID / SESSION_ID must match (default: Prolific's 24 hex characters,
    # app.study.limits); another panel's ids need their own pattern here
    id_pattern: str | None = Field(default=None, max_length=200)
    bonus: BonusRule | None = None


class StudyConfig(_Strict):
    """A whole protocol: pages, conditions, tasks, counterbalancing and learning parameters."""

    id: str = Field(pattern=r"^[a-z0-9_\-]{1,64}$")
    title: str
    design: Literal["between", "within"]
    consent_version: str
    consent_text: str
    instructions_title: str
    instructions_text: str
    demographics: list[FieldSpec]
    quiz: list[QuizItem] = []  # comprehension check after the instructions (none: no check)
    post_study: list[FieldSpec] = []
    comparison: list[FieldSpec] = []
    conditions: list[ConditionSpec] = Field(min_length=1)
    tasks: list[TaskSpec] = Field(min_length=1)
    counterbalance_tasks: bool = True
    label_unchosen: bool = True
    # "mark the rest …" buttons on label lists: off by default, a bulk answer may bias labels
    label_shortcuts: bool = False
    # the welcome page's text (blank lines separate paragraphs); empty: a generic one (issue 23)
    welcome_text: str = ""
    # lab sessions: a "Participant number" box on the welcome page, stored as the participant's
    # label, which the de-identified export includes: off unless a lab needs it (issue 23)
    participant_number: bool = False
    feedback_optional: bool = False
    motion: bool = True  # feedback pages play the step as a short clip (issue 15); false: stills
    max_steps: int = Field(default=60, ge=1)  # safety cut-off of one episode
    reservation_minutes: float = 90.0  # an active session counts for balance this long
    rebalance_excluded: bool = True  # an excluded session frees its cell for the next recruit
    bots_occupy_cells: bool = False  # bot sessions (label "bot:…") count for balance only if set
    completion_code: str | None = None  # a fixed code (Prolific); None = one per session
    completion_redirect: str | None = None  # may contain {code}
    prolific: ProlificSpec | None = None  # takes precedence over the two fields above
    require_recruitment: bool = False  # true: a start needs a valid PROLIFIC_PID (issue 20)
    practice: PracticeSpec | None = None
    learning: LearningSpec = LearningSpec()
    lab: LabSpec | None = None  # present: lab mode (robot, operator console, buttons)
    # experimenter accounts (usernames) who may see the study on the dashboard, with those of
    # `implied users grant`; present (even []): closed to every other experimenter (issue 21)
    experimenters: list[Annotated[str, Field(pattern=r"^[A-Za-z0-9_.@\-]{1,64}$")]] | None = None

    @model_validator(mode="after")
    def _design_rules(self) -> StudyConfig:
        names = [c.name for c in self.conditions]
        if len(set(names)) != len(names):
            raise ValueError("condition names must be unique")
        if self.design == "within" and len(self.conditions) < 2:
            raise ValueError("a within-subjects design needs at least two conditions")
        for task in self.tasks:
            if task.episodes > len(task.initial_states):
                raise ValueError(f"task {task.key}: more episodes than initial states")
        keys = [t.key for t in self.tasks]
        twice = sorted({k for k in keys if keys.count(k) > 1})
        if twice:
            raise ValueError(f"tasks {twice} appear twice: give each task of one domain its own "
                             "id (id = \"...\")")
        if self.lab is not None and (self.label_unchosen or not self.feedback_optional):
            raise ValueError("lab mode: buttons are pressed when the participant wants, so set "
                             "feedback_optional = true and label_unchosen = false")
        return self

    def condition(self, name: str) -> ConditionSpec:
        """The condition called `name`."""
        return next(c for c in self.conditions if c.name == name)


def parse_study(text: str, origin: str = "study file") -> StudyConfig:
    """Validate TOML `text` as a StudyConfig; a mistake raises one `StudyFileError` naming
    `origin`, the line, the key and a "did you mean" (a ValueError)."""
    try:
        return StudyConfig.model_validate(tomllib.loads(text))
    except (ValidationError, tomllib.TOMLDecodeError) as error:
        raise explain(error, text, origin, StudyConfig) from None


def load_study_file(path: Path) -> tuple[StudyConfig, str, str]:
    """(config, source text, sha256 of the text) of the study file at `path`."""
    text = Path(path).read_text(encoding="utf-8")
    return parse_study(text, str(path)), text, hashlib.sha256(text.encode()).hexdigest()


# What serving participants needs of a domain plugin (app.domains.plugin): words and a scene.
SERVING_LAYERS = ("rules", "words", "scene")


def check_domains(config: StudyConfig) -> None:
    """Fail early when a config names a domain, layer, state, name or feature the domains lack."""
    for task in config.tasks:
        plugin = get_plugin(task.domain).require(*SERVING_LAYERS, why="serving participants")
        dom = plugin.rules
        unknown = [s for s in task.initial_states if s not in _state_ids(dom)]
        if unknown:
            raise ValueError(f"task {task.key}: unknown initial states {unknown}")
        if task.options is not None:
            bad = sorted(set(task.options) - set(dom.preference_options))
            if bad or len(set(task.options)) < 2:
                raise ValueError(f"task {task.key}: options {task.options} must name at least "
                                 f"two of {list(dom.preference_options)}")
        _check_names(plugin, task.initial_states)
    if config.practice is not None:
        plugin = get_plugin(config.practice.domain).require(*SERVING_LAYERS,
                                                             why="serving the practice")
        dom = plugin.rules
        _check_names(plugin, [config.practice.initial_state])
        bad = sorted(set(config.practice.weights) - set(dom.feature_names))
        if bad:
            valid = ", ".join(dom.feature_names)
            raise ValueError(f"practice weights: unknown features {bad}; valid: {valid}")


def check_learning(config: StudyConfig) -> None:
    """Fail at load, not inside a participant's request, on learner values the learner refuses."""
    for condition in config.conditions:
        if condition.implication in LLM_NAMES:
            raise ValueError(
                f"condition {condition.name!r}: {condition.implication!r} is an offline baseline "
                "(sec. 5.1), not a live condition; evaluate it with `implied evaluate` or "
                "`implied simulate --methods`. Live: fixed, human, implied, no_prior, implied_knn")
        get_implication(condition.implication)  # ValueError naming the valid models
    LearnerConfig.from_dict(config.learning.model_dump())  # ValueError naming the bad value


def check_study(config: StudyConfig) -> None:
    """Every check that needs the domains or the learner: what pydantic alone cannot see."""
    check_domains(config)
    check_learning(config)


def _check_names(plugin: Any, initial_states: Any) -> None:
    """Every place and item kind of the initial states has a participant-facing name."""
    names = plugin.words.names
    for which in initial_states:
        state = plugin.rules.initial_state(which)
        places = [loc for loc, _ in state.locations if loc not in names.places]
        kinds = sorted({kind_of(i) for _, items in state.locations for i in items}
                       - set(names.kinds))
        if places or kinds:
            raise DomainError(f"domain {plugin.id!r}: its words layer names no "
                             f"{'place ' + ', '.join(places) if places else ''}"
                             f"{'; ' if places and kinds else ''}"
                             f"{'item kind ' + ', '.join(kinds) if kinds else ''} "
                             f"(initial state {which}); add them to its names table")


def _state_ids(dom: Any) -> set[str]:
    return {str(s) for s in dom.initial_state_ids}
