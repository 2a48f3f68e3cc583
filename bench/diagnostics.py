"""Reward quality without RL: does a learned reward rank held-out expert states above random-policy states?

Held-out expert states come from expert episodes with seeds no method saw; random-policy states from the
uniform random baseline. ROC-AUC 1 means every expert state scores above every random one; 0.5 is chance;
below 0.5 the reward is inverted.
"""

from __future__ import annotations

import numpy as np
from scipy import stats
from sklearn.metrics import roc_auc_score

from bench.demos import Demonstrations


def auc(expert_scores: np.ndarray, other_scores: np.ndarray) -> float:
    y = np.r_[np.ones(len(expert_scores)), np.zeros(len(other_scores))]
    return float(roc_auc_score(y, np.r_[expert_scores, other_scores]))


def reward_diagnostics(model, held_out: Demonstrations, random: Demonstrations) -> dict:
    """AUC and means of r̃ (and f where the model has one), Pearson/Spearman of r̃ with the true reward."""
    e_r = model.reward(held_out.obs, held_out.acts, held_out.next_obs)
    b_r = model.reward(random.obs, random.acts, random.next_obs)
    out = {
        "auc_reward_expert_vs_random": auc(e_r, b_r),
        "mean_reward_expert": float(np.mean(e_r)),
        "mean_reward_random": float(np.mean(b_r)),
    }
    if hasattr(model, "state_score"):
        out["auc_f_expert_vs_random"] = auc(model.state_score(held_out.obs), model.state_score(random.obs))
    pooled_r = np.r_[e_r, b_r]
    true_r = np.r_[held_out.rewards, random.rewards]
    if np.std(true_r) > 0 and np.std(pooled_r) > 0:
        out["pearson_true_reward"] = float(stats.pearsonr(pooled_r, true_r).statistic)
        out["spearman_true_reward"] = float(stats.spearmanr(pooled_r, true_r).statistic)
    return out
