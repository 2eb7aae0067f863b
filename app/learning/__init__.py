"""The robot's learner: PIE (Eq. 1), implication models (sec. 2, Eq. 4), GP, β fitting, metrics.

Glossary: paper symbol -> code name (shape). N feedback sets, A feasible actions of a set (padded),
n feasible actions of one set, d preference features, k belief samples.

=====================  ==================================================================
w                      true preference weights, ``w_true`` (d,), unit norm (a preference option)
ŵ                      estimate ``Belief.estimate`` (d,): normalised mean of ``Belief.samples``
belief samples         ``Belief.samples`` (k, d), unit norm, k = ``LearnerConfig.weight_samples``
φ_c(s, a)              ``Options.phi`` (n, d); padded ``FeedbackArrays.phi`` (N, A, d)
R_goal_c(s, a)         ``Options.r_goal`` (n,); padded ``FeedbackArrays.r_goal`` (N, A)
R_c = R_goal + γ w·φ   ``policy.combined_reward(r_goal, phi, w, gamma)`` (n,)
β_R, β_exp, β_imp      ``LearnerConfig.beta_R / beta_exp / beta_imp``; per set ``.beta``
γ                      ``LearnerConfig.gamma`` (preference vs goal reward)
B_m(s, a)              exp of ``u`` in ``pie.value_and_gradient`` (Boltzmann term of Eq. 1)
f⁺ / f⁻                ``FeedbackArrays.accepted`` (N, A) bool / ``valid & ~accepted``
F                      ``FeedbackArrays`` built by ``pie.pack(history, labels, ...)``
o = (s, a, c, m, t, e) one feasible action of an ``Options``: s -> ``state_text``, a -> ``keys[i]``,
                       c -> ``collaborator``, m -> ``modality``, t -> ``t``,
                       e = direct iff ``i == chosen`` else derived
y′ (direct label)      ``Options.direct`` (bool, None = no feedback this step)
derived labels         ``labels``: list (one per Options) of {unchosen key: accepted?}
D                      ``implication.direct_evidence(history)`` -> Z (|D|, d + 1), y (|D|,)
z(o)                   ``Options.z`` = [R_goal_c, φ_c] (n, d + 1)
μ(o), v(o)             ``LinearGPClassifier.probability_moments(Z)`` (mean, var of σ(f)), v ≤ 1/4
λ(o) = 1 − 4v(o)       ``implication.mixture(p_fixed, mu, v)`` (Eq. 4)
τ                      ``LearnerConfig.tau`` (accepted iff P > τ)
σ_l², σ_b²             ``LearnerConfig.signal_variance / bias_variance`` (GP kernel)
M                      ``LearnerConfig.mc_samples`` (None = 32-node Gauss–Hermite)
π_R(a|s)               ``policy.robot_policy(config, r_goal, phi, estimate)`` (n,)
=====================  ==================================================================
"""

from app.learning.evidence import Options, options_for
from app.learning.implications import get_implication, register
from app.learning.learner import Belief, LearnerConfig, UpdateResult, initial_belief, update
from app.learning.policy import greedy_action, robot_policy, sample_action, seed_rng

__all__ = [
    "Belief",
    "LearnerConfig",
    "Options",
    "UpdateResult",
    "get_implication",
    "greedy_action",
    "initial_belief",
    "options_for",
    "register",
    "robot_policy",
    "sample_action",
    "seed_rng",
    "update",
]
