"""Simulated participants' choice and judgement models (sec. 3, issue 14).

Both models hold a true preference option (unit w of the domain) and the combined reward of
sec. 2, R_c(s, a) = R_goal_c(s, a) + γ w·φ_c(s, a), for either collaborator c.

`SimulatedHuman` (the default, ``--human-model random_utility``) is a shared random-utility model:

* Acting: the human perceives U_H(a) = R_H(s, a) + G_a / β with G_a ~ Gumbel(0, 1) and takes
  argmax U_H — exactly a Boltzmann choice P(a) ∝ exp(β R_H), but the perceived utilities are kept.
* Its own unchosen actions are accepted iff U_H(a) + σ_j ε_a ≥ max U_H − δ_own, ε_a ~ N(0, 1): the
  same perceived utilities as the choice, so a slip (argmax U_H not the best R_H) is not
  contradicted by accepting the better action it did not take.
* The robot's options are perceived as U_R(a) = R_R(s, a) + σ_p η_a, η_a ~ N(0, 1); the button
  accepts the executed a_R iff U_R(a_R) ≥ max U_R − δ_b, an unchosen robot action is accepted iff
  U_R(a) ≥ max U_R − δ_alt.
* Lapse: each label and the button is, with probability `lapse`, a fair coin instead.

`MixtureHuman` (``--human-model mixture``, issue 25; not the default: its worst held-out miss is
the larger, docs/learning_sim.md "Model comparison") presses the button exactly so,
then at each step, with probability ρ, labels every unchosen action as the fixed rule implies
from that press (rule-following: the robot's alternatives get the opposite of the button, its
own unchosen actions are rejected), otherwise judges them as above (deliberating). ρ is the
participant's own, drawn once from Beta(rho_a, rho_b) by inverse CDF of one uniform of its
generator, and kept with its parameters (`params()["rho"]`).

Its parameters per domain are the plugin's `humans` layer (`human_presets`), fitted by
`bench/calibrate.py` to the paper's behaviour statistics only (timestep / label inconsistency,
robot rejection rate); see docs/learning_sim.md. `BoltzmannHuman` is the former model
(``--human-model boltzmann``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from app.learning.evidence import action_arrays, match_key
from app.learning.policy import combined_reward, sample_action

__all__ = [
    "BOLTZMANN_DEFAULTS",
    "DEFAULT_HUMAN_MODEL",
    "HUMAN_MODELS",
    "MIXTURE_PARAMS",
    "RANDOM_UTILITY_PARAMS",
    "BoltzmannHuman",
    "MixtureHuman",
    "SimulatedHuman",
    "decide",
    "draw_noise",
    "default_judge",
    "draw_rho",
    "has_preset",
    "uncalibrated_defaults",
    "preset_version",
    "calibration_targets",
    "preset_warning",
    "human_model",
    "human_presets",
    "make_human",
]

# Random-utility presets live on each domain's plugin (its ``humans`` layer: parameters fitted by
# `bench/calibrate.py` to the targets beside them; docs/learning_sim.md "Presets"). Only the
# paper's behaviour statistics are targets, never L2 or any method comparison (issue 14).
RANDOM_UTILITY_PARAMS = ("beta", "judge_noise", "own_margin", "perception_noise",
                         "button_margin", "alt_margin", "lapse")
# the mixture judge: the random-utility parameters plus the Beta(rho_a, rho_b) of ρ (issue 25)
MIXTURE_PARAMS = (*RANDOM_UTILITY_PARAMS, "rho_a", "rho_b")
PARAMS = {"random_utility": RANDOM_UTILITY_PARAMS, "mixture": MIXTURE_PARAMS}
# the judge `simulate` / `power` use unless told: the one with the smaller worst-case held-out
# miss of the calibration targets over seeds 0, 7-12 (docs/learning_sim.md, "Model comparison")
DEFAULT_HUMAN_MODEL = "random_utility"


def human_presets(domain_name: str, kind: str = "random_utility") -> dict[str, float]:
    """`domain_name`'s preset of judge `kind`; ValueError saying what to pass when it has none."""
    from app.domains import get_plugin

    plugin = get_plugin(domain_name)
    preset = None if plugin.humans is None else plugin.humans.preset(kind)
    if not preset:
        raise ValueError(
            f"domain {domain_name!r} has no {kind} simulated-human preset; pass "
            "--human-model boltzmann, or give every parameter "
            f"({', '.join(PARAMS[kind])}) as overrides")
    return dict(preset)


# A domain without a preset (a lab's own, before `bench/calibrate.py --targets`): the judges'
# documented defaults (docs/learning_sim.md, "Domains without paper targets"). They are the
# constructors' defaults, fitted to nothing: the participant is uncalibrated, and the CLI says so.
UNCALIBRATED = {
    "random_utility": {"beta": 1.0, "judge_noise": 0.25, "own_margin": 0.5,
                       "perception_noise": 0.5, "button_margin": 0.5, "alt_margin": 0.5,
                       "lapse": 0.0},
}
UNCALIBRATED["mixture"] = {**UNCALIBRATED["random_utility"], "rho_a": 1.0, "rho_b": 1.0}


def uncalibrated_defaults(kind: str) -> dict[str, float]:
    """The documented defaults of judge `kind` for a domain without a preset."""
    return dict(UNCALIBRATED[kind])


def has_preset(domain_name: str, kind: str) -> bool:
    """Whether `domain_name` carries a fitted preset of judge `kind`."""
    from app.domains import get_plugin

    humans = get_plugin(domain_name).humans
    return humans is not None and bool(humans.preset(kind))


def default_judge(domain_name: str) -> str:
    """The judge a domain's participants get unless told: `DEFAULT_HUMAN_MODEL`, or the
    random-utility judge where the domain has only that preset."""
    if not has_preset(domain_name, DEFAULT_HUMAN_MODEL) and has_preset(domain_name,
                                                                         "random_utility"):
        return "random_utility"
    return DEFAULT_HUMAN_MODEL


def preset_version(domain_name: str, kind: str) -> str:
    """The version (fit date) of `domain_name`'s `kind` preset ("" when none is recorded)."""
    from app.domains import get_plugin

    humans = get_plugin(domain_name).humans
    return "" if humans is None else humans.versions.get(kind, "")


def calibration_targets(domain_name: str) -> dict[str, float]:
    """What `domain_name`'s preset was fitted to (empty when the paper gives no targets)."""
    from app.domains import get_plugin

    humans = get_plugin(domain_name).humans
    return dict(humans.calibration_targets) if humans is not None else {}


def preset_warning(domain_name: str, given: Mapping[str, Any] | None = None) -> str | None:
    """Why the domain's preset may not fit the installed domain (None: it does, or is unused).

    A preset records the behaviour fingerprint it was calibrated on (`HumanPresets.calibrated_on`);
    when the installed domain's behaviour differs, the preset's figures may no longer hold.
    `given` is the human model asked for (`{"model": ..., parameter: value}`): the Boltzmann
    model and a fully specified random-utility model do not use the preset.
    """
    from app.domains import get_plugin
    from app.domains.fingerprint import fingerprint

    given = dict(given or {})
    kind = given.pop("model", None) or default_judge(domain_name)
    if kind not in PARAMS or set(PARAMS[kind]) <= set(given):
        return None
    plugin = get_plugin(domain_name)
    recorded = "" if plugin.humans is None else plugin.humans.fingerprint(kind)
    if not recorded:
        return None
    installed = fingerprint(plugin)["behaviour"]
    if installed == recorded:
        return None
    return (f"warning: the simulated participant was calibrated on another version of domain "
            f"{domain_name!r} ({kind} judge: behaviour fingerprint {recorded}, installed "
            f"{installed}); its preset may no longer reproduce its calibration targets")


# The former model (until 2026-12-18): Boltzmann acting, an independent noisy judge. β = 0.5 was
# chosen to reproduce the Human-vs-Fixed L2 gap, i.e. tuned to a result (issue 14).
BOLTZMANN_DEFAULTS: dict[str, float | None] = {
    "beta": 0.5, "noise": 0.25, "tolerance": 0.5, "threshold": None,
}
HUMAN_MODELS = ("random_utility", "mixture", "boltzmann")


def human_model(kind: str, domain_name: str, overrides: dict[str, Any] | None = None) -> dict:
    """The full parameter set of model `kind` in a domain: its preset (or defaults) + overrides."""
    if kind not in HUMAN_MODELS:
        raise ValueError(f"unknown human model {kind!r}; valid: {', '.join(HUMAN_MODELS)}")
    if kind in PARAMS and set(PARAMS[kind]) <= set(overrides or {}):
        base: dict[str, Any] = dict.fromkeys(PARAMS[kind], 0.0)  # all given
    elif kind in PARAMS:
        base = human_presets(domain_name, kind)
    else:
        base = dict(BOLTZMANN_DEFAULTS)
    unknown = set(overrides or {}) - set(base)
    if unknown:
        raise ValueError(f"unknown {kind} human-model parameter(s) {sorted(unknown)}; "
                         f"valid: {', '.join(base)}")
    return {"model": kind, **base, **(overrides or {})}


def make_human(domain: Any, option: str, rng: np.random.Generator, model: dict,
               gamma: float = 5.0) -> SimulatedHuman | BoltzmannHuman:
    """The human `model` (as returned by `human_model`) describes."""
    params = {k: v for k, v in model.items() if k != "model"}
    classes = {"random_utility": SimulatedHuman, "mixture": MixtureHuman,
               "boltzmann": BoltzmannHuman}
    return classes[model.get("model", "random_utility")](domain, option, rng, gamma=gamma,
                                                          **params)


class _Human:
    """What both models share: the true w and the combined reward of either agent's actions."""

    def __init__(self, domain: Any, option: str, rng: np.random.Generator, gamma: float) -> None:
        if option not in domain.preference_options:
            valid = ", ".join(domain.preference_options)
            raise ValueError(f"unknown preference option {option!r}; valid: {valid}")
        self.domain = domain
        self.option = option
        self.rng = rng
        self.gamma = gamma
        self.w = np.asarray(domain.preference_options[option], dtype=float)

    def rewards(self, state: Any, agent: str) -> tuple[list[str], np.ndarray]:
        """Feasible keys of `agent` and their combined reward under the true w."""
        actions, r_goal, phi = action_arrays(self.domain, state, agent)
        return [a.key for a in actions], combined_reward(r_goal, phi, self.w, self.gamma)


def decide(
    r_human: np.ndarray, r_robot: np.ndarray, robot: np.ndarray, noise: dict[str, np.ndarray],
    params: dict[str, float],
) -> dict[str, np.ndarray]:
    """The random-utility decisions of n steps at once (rows padded with -inf rewards).

    `noise` holds standard draws per step and action: ``gumbel``, ``judge`` (own, N(0, 1)),
    ``perceive`` (robot, N(0, 1)), ``lapse_human``, ``lapse_robot`` (U(0, 1)) and
    ``lapse_button`` (n,); for the mixture judge also ``follow`` (n,, U(0, 1)) with
    ``params["rho"]`` (scalar or per step): a step with follow < ρ labels by the fixed rule from
    the (lapsed) button. Returns the perceived ``utility`` U_H, the ``chosen`` own action,
    ``own`` and ``robot_labels`` acceptances (n, A) and the ``button`` (n,); one function for the
    live participant and the calibration, so both use the same model.
    """
    valid_h, valid_r = np.isfinite(r_human), np.isfinite(r_robot)
    beta = max(float(params["beta"]), 1e-12)
    utility = np.where(valid_h, r_human + noise["gumbel"] / beta, -np.inf)
    chosen = np.argmax(utility, axis=1)
    best = utility.max(axis=1, keepdims=True)
    own = utility + params["judge_noise"] * noise["judge"] >= best - params["own_margin"]
    perceived = np.where(valid_r, r_robot + params["perception_noise"] * noise["perceive"],
                         -np.inf)
    best_r = perceived.max(axis=1)
    executed = perceived[np.arange(len(robot)), robot]
    button = executed >= best_r - params["button_margin"]
    robot_labels = perceived >= best_r[:, None] - params["alt_margin"]
    lapse = float(params.get("lapse", 0.0))
    button = _lapse(button, noise["lapse_button"], lapse)
    if "follow" in noise:  # rule-following steps: the fixed rule of sec. 2 from the press
        follow = (noise["follow"] < np.asarray(params["rho"]))[:, None]
        own = own & ~follow
        robot_labels = np.where(follow, ~button[:, None], robot_labels)
    own = _lapse(own, noise["lapse_human"], lapse) & valid_h
    robot_labels = _lapse(robot_labels, noise["lapse_robot"], lapse) & valid_r
    return {"utility": utility, "chosen": chosen, "own": own, "robot_labels": robot_labels,
            "button": button}


def _lapse(decision: np.ndarray, u: np.ndarray, rate: float) -> np.ndarray:
    """With probability `rate` a fair coin (u < rate / 2) replaces the decision."""
    return np.where(u < rate, u < rate / 2.0, decision)


def draw_noise(rng: np.random.Generator, shape_h: tuple[int, int],
               shape_r: tuple[int, int], mixture: bool = False) -> dict[str, np.ndarray]:
    """The standard draws `decide` needs, in a fixed order (a participant replays from its rng);
    the mixture judge's ``follow`` comes last, so the random-utility stream is unchanged."""
    noise = {
        "gumbel": rng.gumbel(size=shape_h),
        "judge": rng.standard_normal(shape_h),
        "perceive": rng.standard_normal(shape_r),
        "lapse_human": rng.random(shape_h),
        "lapse_robot": rng.random(shape_r),
        "lapse_button": rng.random(shape_r[0]),
    }
    if mixture:
        noise["follow"] = rng.random(shape_r[0])
    return noise


def draw_rho(u: np.ndarray | float, rho_a: float, rho_b: float) -> np.ndarray:
    """ρ ~ Beta(rho_a, rho_b) by inverse CDF of uniforms `u` (smooth in a, b: the calibration
    re-draws every participant's ρ from the same u under common random numbers)."""
    from scipy.stats import beta

    return np.asarray(beta.ppf(u, max(rho_a, 1e-6), max(rho_b, 1e-6)), dtype=float)


class SimulatedHuman(_Human):
    """Random-utility participant (module docstring): one perception drives act and judgement.

    beta: β of the Gumbel noise on its own utilities (its choice is Boltzmann at β);
    judge_noise σ_j, own_margin δ_own: how its own unchosen actions are judged;
    perception_noise σ_p, button_margin δ_b, alt_margin δ_alt: how the robot's are; lapse: rate
    of coin-flip labels.
    """

    def __init__(self, domain: Any, option: str, rng: np.random.Generator, beta: float = 1.0,
                 judge_noise: float = 0.25, own_margin: float = 0.5,
                 perception_noise: float = 0.5, button_margin: float = 0.5,
                 alt_margin: float = 0.5, lapse: float = 0.0, gamma: float = 5.0) -> None:
        super().__init__(domain, option, rng, gamma)
        values = (beta, judge_noise, own_margin, perception_noise, button_margin, alt_margin)
        if min(values) < 0 or not 0.0 <= lapse <= 1.0:
            raise ValueError("beta, noises and margins must be >= 0 and lapse in [0, 1]")
        self.beta, self.judge_noise, self.own_margin = beta, judge_noise, own_margin
        self.perception_noise, self.button_margin, self.alt_margin = (
            perception_noise, button_margin, alt_margin)
        self.lapse = lapse
        self.last: dict[str, Any] | None = None  # the perceptions of the step in progress

    def params(self) -> dict[str, float]:
        """The model's parameters, for the record."""
        return {"beta": self.beta, "judge_noise": self.judge_noise, "own_margin": self.own_margin,
                "perception_noise": self.perception_noise, "button_margin": self.button_margin,
                "alt_margin": self.alt_margin, "lapse": self.lapse, "gamma": self.gamma}

    mixture = False  # draws no `follow` uniform (MixtureHuman does)

    def _perceive(self, state: Any) -> dict[str, Any]:
        """Draw this step's perceptions of both agents' options (any robot action may be judged)."""
        keys_h, r_h = self.rewards(state, "human")
        keys_r, r_r = self.rewards(state, "robot")
        noise = draw_noise(self.rng, (1, len(keys_h)), (1, len(keys_r)), self.mixture)
        return {"state": state, "keys_h": keys_h, "keys_r": keys_r, "r_h": r_h, "r_r": r_r,
                "noise": noise}

    def choose(self, state: Any) -> str:
        """The human's own action: argmax of its perceived utilities (implicit feedback)."""
        self.last = self._perceive(state)
        zero = np.zeros(1, dtype=int)
        out = decide(self.last["r_h"][None], self.last["r_r"][None], zero, self.last["noise"],
                     self.params())
        return self.last["keys_h"][int(out["chosen"][0])]

    def respond(self, state: Any, robot_key: str, human_key: str) -> tuple[bool, dict, dict]:
        """Button press on the robot's action and labels of both agents' unchosen actions.

        Uses the perceptions `choose` drew for this state; keys may name an instance of a
        collapsed action (``PICK cucumber2 storage``).
        """
        if self.last is None or self.last["state"] is not state:
            self.last = self._perceive(state)
        p = self.last
        robot = match_key(tuple(p["keys_r"]), robot_key)
        own_index = match_key(tuple(p["keys_h"]), human_key)
        out = decide(p["r_h"][None], p["r_r"][None], np.array([robot]), p["noise"],
                     self.params())
        if int(out["chosen"][0]) != own_index:
            raise ValueError(f"{human_key!r} is not the action this participant chose")
        p["utility"] = out["utility"][0]
        robot_labels = {k: bool(v) for i, (k, v) in enumerate(zip(p["keys_r"],
                        out["robot_labels"][0], strict=True)) if i != robot}
        own = {k: bool(v) for i, (k, v) in enumerate(zip(p["keys_h"], out["own"][0],
               strict=True)) if i != own_index}
        return bool(out["button"][0]), robot_labels, own


class MixtureHuman(SimulatedHuman):
    """Step-level mixture judge (module docstring): with probability ρ a step's labels follow
    the fixed rule from the button press, otherwise the random-utility judgement's.

    rho_a, rho_b: the Beta the participant's ρ is drawn from (once, from its generator); `rho`
    given instead fixes it (a recorded participant replays with its own ρ).
    """

    mixture = True

    def __init__(self, domain: Any, option: str, rng: np.random.Generator, rho_a: float = 1.0,
                 rho_b: float = 1.0, rho: float | None = None, **params: Any) -> None:
        super().__init__(domain, option, rng, **params)
        if min(rho_a, rho_b) <= 0:
            raise ValueError("rho_a and rho_b (the Beta of ρ) must be > 0")
        self.rho_a, self.rho_b = rho_a, rho_b
        self.rho = float(draw_rho(rng.random(), rho_a, rho_b)) if rho is None else float(rho)
        if not 0.0 <= self.rho <= 1.0:
            raise ValueError("rho must be in [0, 1]")

    def params(self) -> dict[str, float]:
        """The model's parameters and this participant's ρ, for the record."""
        return {**super().params(), "rho_a": self.rho_a, "rho_b": self.rho_b, "rho": self.rho}


class BoltzmannHuman(_Human):
    """The former model: Boltzmann acting on R_H, an independent noisy judge of both agents.

    beta: rationality of its own action choice; noise: SD of the reward noise of each judgement;
    threshold: the combined reward an action must reach to be accepted on its own merit
    (None: no such bar, only nearness to the best counts);
    tolerance: how far below the best available reward an action may fall and still be accepted.
    """

    def __init__(self, domain: Any, option: str, rng: np.random.Generator, beta: float = 0.5,
                 noise: float = 0.25, tolerance: float = 0.5, threshold: float | None = None,
                 gamma: float = 5.0) -> None:
        super().__init__(domain, option, rng, gamma)
        if beta < 0 or noise < 0 or tolerance < 0:
            raise ValueError("beta, noise and tolerance must be >= 0")
        self.beta, self.noise, self.tolerance, self.threshold = beta, noise, tolerance, threshold

    def params(self) -> dict[str, float | None]:
        """The model's parameters, for the record."""
        return {"beta": self.beta, "noise": self.noise, "tolerance": self.tolerance,
                "threshold": self.threshold, "gamma": self.gamma}

    def choose(self, state: Any) -> str:
        """The human's own action: a Boltzmann draw on R_H (implicit feedback)."""
        keys, reward = self.rewards(state, "human")
        logits = self.beta * (reward - reward.max())
        probs = np.exp(logits) / np.exp(logits).sum()
        return keys[sample_action(probs, self.rng)]

    def judge(self, state: Any, agent: str) -> dict[str, bool]:
        """Accepted? per feasible action of `agent`: good enough or near the best, noisily."""
        keys, reward = self.rewards(state, agent)
        noisy = reward + self.noise * self.rng.standard_normal(len(keys))
        bar = reward.max() - self.tolerance
        if self.threshold is not None:
            bar = min(self.threshold, bar)
        return {k: bool(v >= bar) for k, v in zip(keys, noisy, strict=True)}

    def respond(self, state: Any, robot_key: str, human_key: str) -> tuple[bool, dict, dict]:
        """Button press on the robot's action and labels of both agents' unchosen actions."""
        robot = self.judge(state, "robot")
        human = self.judge(state, "human")
        feedback = robot.pop(tuple(robot)[match_key(tuple(robot), robot_key)])
        human.pop(tuple(human)[match_key(tuple(human), human_key)])
        return feedback, robot, human
