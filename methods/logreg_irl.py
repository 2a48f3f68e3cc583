"""LogReg-IRL (Uchibe, 2018) as the paper describes it (Section 2.3, Section 4).

Stage 1: D1(s) = σ(f(s)) (Eq. 12) separates expert states s* ~ τ* from baseline states s̄ ~ τ̄ (a uniform random
policy) with the cross-entropy L1 (Eq. 15); f(s) then estimates log u*(s)/p̄(s) (Eqs. 13–14).
Stage 2: f frozen, D2(s, s') = σ(f(s) + r̃(s) + γṼ(s') − Ṽ(s)) (Eq. 17) separates expert from baseline
transitions with L2 (Eq. 18). r̃ is the reward (Eq. 16).
"The same as SOLO-IRL with the generator removed, cross-entropy losses, and weight decay 1e-3" (Section 4).

Sample ratio (Eq. 11): log p_a/p_b = f(x) + log(N_b/N_a), where N are the class counts the classifier sees.
With `batching = "balanced"` each minibatch holds as many baseline as expert samples, so the correction is 0;
with `"pooled"` minibatches are drawn from the union and the correction is log(N_baseline/N_expert). Both
stages see the same ratio, so in Eq. (17) the corrections of stage 1 and stage 2 cancel and r̃ is unaffected;
the corrected f (`state_score`) is the density-ratio estimate of Eq. (14).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F

from bench.core.config import option_added_later
from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task
from methods.lmdp import Checkpoint, LMDPConfig, StateReward, adam, autocast, cast_once, d2_logit, lmdp_net
from methods.nets import descend


@dataclass(frozen=True)
class LogRegIRLConfig(LMDPConfig):
    """Table 4 (shared fields in methods.lmdp.LMDPConfig) with Section 4's weight decay and Eq. (11)'s batching."""

    weight_decay: float = 1e-3
    """L2 term added to the gradient (Adam weight_decay; Chainer's WeightDecay hook), Section 4."""
    batch_size: int = 1024
    """Expert samples per minibatch (and as many baseline samples with balanced batching)."""
    batching: Literal["balanced", "pooled"] = "balanced"
    optimizer: Literal["adam", "adamw"] = option_added_later("adam")
    """"adam": weight decay as an L2 term in the gradient (Chainer's WeightDecay hook, as Section 4 implies);
    "adamw": decoupled weight decay (Loshchilov & Hutter), an ablation of what drives r̃ to a constant."""


class _LabelledSampler:
    """Minibatches of (s, s', label) with label 1 for expert, 0 for baseline."""

    def __init__(self, expert, baseline, batching: str, device: torch.device, seed: int) -> None:
        def t(x: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(x, dtype=torch.float32, device=device)

        self.e, self.e_next = t(expert.obs), t(expert.next_obs)
        self.b, self.b_next = t(baseline.obs), t(baseline.next_obs)
        self.batching, self.device = batching, device
        self.gen = torch.Generator(device=device).manual_seed(seed)

    @property
    def log_ratio_correction(self) -> float:
        """Eq. (11)'s log(N_b/N_a) for the class counts the classifier sees."""
        return 0.0 if self.batching == "balanced" else math.log(len(self.b) / len(self.e))

    def sample(self, batch: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if self.batching == "balanced":
            ie = torch.randint(len(self.e), (batch,), generator=self.gen, device=self.device)
            ib = torch.randint(len(self.b), (batch,), generator=self.gen, device=self.device)
        else:
            pick = torch.randint(len(self.e) + len(self.b), (2 * batch,), generator=self.gen, device=self.device)
            ie, ib = pick[pick < len(self.e)], pick[pick >= len(self.e)] - len(self.e)
        s = torch.cat([self.e[ie], self.b[ib]])
        s_next = torch.cat([self.e_next[ie], self.b_next[ib]])
        label = torch.cat([torch.ones(len(ie), device=self.device), torch.zeros(len(ib), device=self.device)])
        return s, s_next, label


def cross_entropy(logit: torch.Tensor, label: torch.Tensor, batching: str) -> torch.Tensor:
    """Eqs. (15)/(18): −E_baseline[log(1 − D)] − E_expert[log D].

    Balanced: the two expectations as written, one per class. Pooled: the mean over the pooled batch, whose
    class prior is the count ratio that Eq. (11) corrects for.
    """
    if batching == "pooled":
        return F.binary_cross_entropy_with_logits(logit, label)
    expert, base = label == 1, label == 0
    return F.binary_cross_entropy_with_logits(logit[expert], label[expert]) + F.binary_cross_entropy_with_logits(
        logit[base], label[base]
    )


def _log_d(log: RunLog, stage: str, step: int, loss: torch.Tensor, logit: torch.Tensor, label: torch.Tensor) -> None:
    """The curves of Figs. 6–7: the loss and the mean D on expert ("true") and baseline ("fake") samples."""
    d = torch.sigmoid(logit.detach())
    log.log(step, **{f"{stage}_loss_d": loss.item(), f"{stage}_d_true": d[label == 1].mean().item(),
                     f"{stage}_d_fake": d[label == 0].mean().item()})


def _optimizer(params, cfg: LogRegIRLConfig, **options) -> torch.optim.Optimizer:
    """Adam with Section 4's weight decay: as an L2 gradient term, or decoupled (AdamW) for the ablation."""
    if cfg.optimizer == "adamw":
        return torch.optim.AdamW(params, weight_decay=cfg.weight_decay, **options)
    return adam(params, cfg, weight_decay=cfg.weight_decay, **options)


class _CorrectedStateReward(StateReward):
    """StateReward whose f includes Eq. (11)'s sample-ratio correction."""

    def __init__(self, *args, correction: float, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.correction = correction

    def state_score(self, obs: np.ndarray) -> np.ndarray:
        return super().state_score(obs) + self.correction


@register
class LogRegIRL:
    name = "logreg-irl"
    needs = frozenset({"expert_states", "baseline"})
    returns = "reward"
    config_cls = LogRegIRLConfig
    description = "LogReg-IRL (Uchibe 2018, paper Sec. 2.3): logistic density-ratio IRL vs random-policy baseline"
    report = ReportInfo("lmdp", order=30, paper_row="LogReg-IRL")

    def fit(self, task: Task, cfg: LogRegIRLConfig, seed: int, log: RunLog) -> Learned:
        if task.baseline is None:
            raise ValueError("LogReg-IRL needs baseline trajectories")
        dev = task.device
        torch.manual_seed(seed)
        n = task.demos.obs.shape[1]
        data = _LabelledSampler(task.demos, task.baseline, cfg.batching, dev, seed)

        # ---- Stage 1: D1 = σ(f(s)), cross-entropy L1 (Eq. 15) ----
        steps1 = cfg.epochs_stage1 * cfg.steps_per_epoch_stage1
        steps2 = cfg.epochs_stage2 * cfg.steps_per_epoch_stage2
        totals = {"stage1": steps1, "stage2": steps2}
        ckpt = Checkpoint(task.workdir / "logreg_irl.pt" if task.workdir else None, cfg.checkpoint_every,
                          {"data": data.gen}, cfg.leaky_slope)
        f = lmdp_net(n, cfg).to(dev)
        opt_f = _optimizer(f.parameters(), cfg, lr=cfg.lr_f)
        stage1 = {"f": f, "opt_f": opt_f}
        for step in range(ckpt.resume("stage1", stage1, log), steps1):
            s, _, label = data.sample(cfg.batch_size)
            with autocast(dev, cfg.amp):
                logit = f(s).squeeze(-1).float()
            loss = cross_entropy(logit, label, cfg.batching)  # Eq. (15)
            descend(opt_f, loss)
            if step % cfg.log_every == 0 or step == steps1 - 1:
                _log_d(log, "stage1", step, loss, logit, label)
            ckpt.step("stage1", step + 1, totals, stage1, log)

        # ---- Stage 2: f frozen, D2 = σ(f + r̃ + γṼ' − Ṽ), cross-entropy L2 (Eq. 18) ----
        f.eval().requires_grad_(False)
        r = lmdp_net(n, cfg).to(dev)
        v = lmdp_net(n, cfg).to(dev)
        opt = _optimizer([{"params": r.parameters(), "lr": cfg.lr_r}, {"params": v.parameters(), "lr": cfg.lr_v}],
                         cfg)
        f_d2 = cast_once(f) if cfg.amp == "bf16" else f
        stage2 = {"f": f, "r": r, "v": v, "opt": opt}
        for step in range(ckpt.resume("stage2", stage2, log), steps2):
            s, s_next, label = data.sample(cfg.batch_size)
            with autocast(dev, cfg.amp):
                logit = d2_logit(f_d2, r, v, s, s_next, cfg.gamma).float()
            loss = cross_entropy(logit, label, cfg.batching)  # Eq. (18)
            descend(opt, loss)
            if step % cfg.log_every == 0 or step == steps2 - 1:
                _log_d(log, "stage2", step, loss, logit, label)
                # Where weight decay takes r̃: its weights' norm per Linear layer (all → 0 leaves r̃ its last bias)
                log.log(step, **{f"stage2_r_weight_norm_layer{i}": w.norm().item()
                                 for i, w in enumerate(p for name, p in r.named_parameters() if name.endswith("weight"))})
            ckpt.step("stage2", step + 1, totals, stage2, log)
        log.metrics["log_ratio_correction"] = data.log_ratio_correction
        reward = _CorrectedStateReward(f, r, v, cfg.gamma, dev, correction=data.log_ratio_correction)
        return Learned(reward=reward, reward_source=cfg.reward_source)
