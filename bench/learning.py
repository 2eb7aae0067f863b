"""Learner timings: PIE update and IMPLIED relabelling vs history length, GP vs scikit-learn.

Run: ``.venv/bin/python bench/learning.py`` (about half a minute on 2 cores). Histories are
synthetic, shaped like the sandwich domain (8 robot and 8 human actions per step, d = 10), drawn
from a random true w. BLAS runs single-threaded unless OPENBLAS_NUM_THREADS says otherwise.
Times are medians of repeated runs in this process; ratios compare against a baseline measured
in the same run (the 10-step history; scikit-learn's GPC).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: threads only add contention

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.learning import pie  # noqa: E402
from app.learning.evidence import Options  # noqa: E402
from app.learning.gp import LinearGPClassifier  # noqa: E402
from app.learning.implication import fixed_labels, get_implication  # noqa: E402
from app.learning.learner import LearnerConfig, initial_belief, update  # noqa: E402

LENGTHS = (10, 50, 200, 1000)
ACTIONS, DIM = 8, 10


def synthetic_history(steps: int, rng: np.random.Generator) -> list[Options]:
    """`steps` joint steps from a true w: a Boltzmann human, a random robot judged by R_R."""
    w_true = rng.normal(size=DIM)
    w_true /= np.linalg.norm(w_true)
    history = []
    for t in range(steps):
        for who, modality in (("robot", "explicit"), ("human", "implicit")):
            r_goal = rng.choice([-0.3, 0.7], size=ACTIONS)
            phi = rng.choice([-1.0, 0.0, 0.0, 1.0], size=(ACTIONS, DIM))
            reward = r_goal + 5.0 * phi @ w_true
            if who == "human":
                p = np.exp(reward - reward.max())
                chosen, direct = int(rng.choice(ACTIONS, p=p / p.sum())), True
            else:
                chosen = int(rng.integers(ACTIONS))
                direct = bool(reward[chosen] >= np.median(reward))
            history.append(
                Options(t, who, modality, tuple(f"A{i}" for i in range(ACTIONS)), r_goal, phi,
                        chosen, direct)
            )
    return history


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of `fn` in milliseconds."""
    fn()  # warm-up: first-call imports and allocations are not the steady state
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * float(np.median(times))


def bench_pie() -> None:
    """One update after a new step (warm belief from the previous step), default settings."""
    print("PIE update (fixed rule, criterion=step, warm start, lr 1e-4, 10 samples)")
    print(f"{'steps':>6} {'update ms':>10} {'per step µs':>12} {'iters':>6} {'grad-eval ms':>13}")
    config = LearnerConfig()
    base = None
    for steps in LENGTHS:
        rng = np.random.default_rng(steps)
        history = synthetic_history(steps, rng)
        previous = update(config, history[:-2], initial_belief(DIM, rng), rng).belief
        ms = median_ms(lambda h=history, b=previous, r=rng: update(config, h, b, r), 7)
        result = update(config, history, previous, rng)
        arrays = pie.pack(history, fixed_labels(history), 1.0, 1.0, 5.0)
        grad_ms = median_ms(lambda a=arrays, w=previous.samples: pie.value_and_gradient(a, w), 15)
        base = base or ms / steps
        print(
            f"{steps:>6} {ms:>10.2f} {1000 * ms / steps:>12.1f} "
            f"{np.mean(result.belief.iterations):>6.1f} {grad_ms:>13.3f}"
            f"   (per-step cost x{ms / steps / base:.2f} of 10 steps)"
        )


def bench_ascent() -> None:
    """The compiled ascent (`pie.refine`) against its numpy reference on the same refinements."""
    print("\nPIE refinement: compiled (app/learning/ascent.py) vs numpy reference, warm start")
    config = LearnerConfig()
    settings = (config.learning_rate, config.max_iteration, config.convergence_threshold)
    for steps in LENGTHS[:3]:
        rng = np.random.default_rng(steps)
        history = synthetic_history(steps, rng)
        start = update(config, history[:-2], initial_belief(DIM, rng), rng).belief.samples
        arrays = pie.pack(history, fixed_labels(history), 1.0, 1.0, 5.0)
        fast = median_ms(lambda a=arrays, s=start: pie.refine(a, s, *settings), 9)
        slow = median_ms(lambda a=arrays, s=start: pie.refine_reference(a, s, *settings), 9)
        print(f"{steps:>6} steps  compiled {fast:8.2f} ms  numpy {slow:8.2f} ms  "
              f"speed-up x{slow / fast:.1f}")


def bench_relabel() -> None:
    """IMPLIED: fit the GP on all direct evidence and relabel every past unchosen action."""
    print("\nIMPLIED relabelling of the whole history (GP fit + Eq. 4 for every unchosen action)")
    config = LearnerConfig(implication="implied")
    implied = get_implication("implied")
    for steps in LENGTHS:
        rng = np.random.default_rng(steps)
        history = synthetic_history(steps, rng)
        ms = median_ms(lambda h=history, r=rng: implied(h, config, r), 5)
        print(f"{steps:>6} steps {ms:>9.2f} ms   ({1000 * ms / steps:.0f} µs per step)")


def bench_gp() -> None:
    """LinearGPClassifier vs GaussianProcessClassifier: fit on n points, predict moments on n."""
    from sklearn.gaussian_process import GaussianProcessClassifier
    from sklearn.gaussian_process.kernels import ConstantKernel, DotProduct

    print("\nGP fit + predict (latent mean/var and μ, v) vs scikit-learn GPC (optimizer=None)")
    kernel = ConstantKernel(1.0, "fixed") * DotProduct(
        sigma_0=0.0, sigma_0_bounds="fixed"
    ) + ConstantKernel(0.2, "fixed")
    for n in (50, 200, 1000):
        rng = np.random.default_rng(n)
        Z = rng.normal(size=(n, DIM + 1))
        y = rng.random(n) < 1 / (1 + np.exp(-Z[:, 0] + 0.5 * Z[:, 1]))
        Zs = (Z - Z.mean(axis=0)) / Z.std(axis=0)

        def ours(Z: np.ndarray = Z, y: np.ndarray = y) -> object:
            return LinearGPClassifier().fit(Z, y).probability_moments(Z)

        def theirs(Zs: np.ndarray = Zs, y: np.ndarray = y) -> object:
            gpc = GaussianProcessClassifier(kernel, optimizer=None).fit(Zs, y)
            return gpc.latent_mean_and_variance(Zs), gpc.predict_proba(Zs)

        ours_ms = median_ms(ours, 51)
        theirs_ms = median_ms(theirs, 1 if n == 1000 else 9)
        print(f"n={n:>5}  ours {ours_ms:8.2f} ms  sklearn {theirs_ms:9.2f} ms  "
              f"speed-up x{theirs_ms / ours_ms:.0f}")


if __name__ == "__main__":
    bench_pie()
    bench_ascent()
    bench_relabel()
    bench_gp()
