"""SOLO-IRL: State-Only Learned One-class classifier for IRL (the paper's Algorithm 1, Sections 3.1–3.4).

Stage 1 (Algorithm 1, lines 1–8):
    D1(s) = σ(f(s))                                       Eq. (12)
    s̄_t = R1(s*_t + ν1)                                   Eq. (19)
    D1 minimises L_adv(D) (Eq. 22); R1 minimises L_adv(G) + L_rec(G1) (Eqs. 23, 24).
Stage 2 (lines 9–18), f frozen:
    D2(s, s') = σ(f(s) + r̃(s) + γṼ(s') − Ṽ(s))           Eq. (17)
    s̄_t = R2(s*_t + ν2),  s̄_{t+1} = R3(s*_t + ν2)         Eqs. (20), (21)
    D2 minimises L_adv(D) (Eq. 22); R2, R3 minimise L_adv(G) + L_rec(G2) (Eqs. 23, 25).
Returns r̃ (and Ṽ, f). Needs expert states only: no actions, no baseline, no env.

Ambiguities the paper leaves open: `AMBIGUITIES` below (the report lists them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch import nn

from bench.core.config import none_written_as, option_added_later
from bench.core.demos import distance_from
from bench.core.envs import LabelNoise, NoiseSpec, NormalNoise
from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task
from methods.lmdp import (
    Checkpoint,
    ExpertSampler,
    LMDPConfig,
    StateReward,
    adam,
    autocast,
    cast_once,
    d2_logit,
    lmdp_net,
)
from methods.nets import LEAKY_SLOPE, Init, Standardise, descend, initialise, without_weight_grads


@dataclass(frozen=True)
class SoloIRLConfig(LMDPConfig):
    """Table 4 (shared fields in methods.lmdp.LMDPConfig), the generators and Appendix B.1's noise."""

    gen_hidden: int = 1024
    """Hidden width of the generators' encoder and decoder (not in the paper: chosen equal to `hidden`)."""
    gen_latent: int = 128
    """Encoder output / decoder input width (not in the paper)."""
    lr_gen: float = 1e-4
    """Learning rate of R1, R2, R3 (Table 4)."""
    noise_std: float | None = none_written_as(-1.0)
    """Override the std of every Normal noise dim (Fig. 8 sweep); None: the env's spec (paper B.1). Written as
    -1.0, its placeholder before it was optional, so that the recorded runs keep their keys."""
    rec_weight: float = 1.0
    """Weight of L_rec against L_adv(G): the paper adds them (1)."""
    rec_norm: Literal["l2", "squared"] = "l2"
    """Eq. (24): "l2" = per-sample ‖·‖₂ as written; "squared" = ‖·‖₂² (ALOCC's implementation)."""
    d_is_probability: bool = True
    """Eqs. (22–23) on D = σ(logit), as LSGAN-on-probability; False: on the logit (classic LSGAN)."""
    noisy_negatives: bool = False
    """Variant (not in the paper): D also sees the generator's noisy inputs s* + ν as fakes in Eq. (22), so it
    learns to reject states off the expert manifold in every direction, not only along the generator's bias."""
    normalize_obs: bool = False
    """Variant: standardise states by the expert's mean/std before every network (not in the paper)."""
    amp: Literal["off", "bf16"] = "off"
    """As LMDPConfig.amp, but always part of SOLO-IRL's run key (it was from its first runs)."""

    # Ablations (issue: settle the reproduction). Each is a reading the paper leaves open, or a piece of the method
    # taken out; all off by default, i.e. the faithful method.
    f_dropout_in_stage2: bool = option_added_later(False)
    """Leave f's dropout on while it is frozen in stage 2 (Chainer keeps a link's dropout on unless told
    otherwise; Algorithm 1 only says "disable f updates"). False: f runs in eval mode, as written."""
    adv_weight: float = option_added_later(1.0)
    """Weight of the adversarial term L_adv(G) (Eq. 23) in the generators' loss; 0: reconstruction only."""
    fakes: Literal["generator", "noisy_input"] = option_added_later("generator")
    """What the discriminators see as fakes: the generators' output (Eqs. 19–21), or the noisy input s* + ν itself
    (no generator; the generators are then not trained)."""
    reward_rule: Literal["direct", "refined"] = option_added_later("direct")
    """What scores a state after training: f(s), r̃(s), Ṽ(s) as the paper writes it, or ALOCC's test-time rule
    D(R(s)) — f(R1(s)), r̃(R2(s)), Ṽ(R2(s)), every state refined by its stage's generator first."""

    def __post_init__(self) -> None:
        if self.noise_std is not None and not self.noise_std >= 0:
            raise ValueError(f"noise_std must be ≥ 0, got {self.noise_std} (leave it out for the env's spec)")


class Noise:
    """s* + ν per dimension (paper App. B.1): "Normal" adds N(0, σ²); "Label" is min(max(s + ν, 0), 1) with
    ν ∈ {-1, 0, 1} drawn with the given probabilities. `std_override` replaces every Normal σ (Fig. 8)."""

    def __init__(self, spec: NoiseSpec, n: int, std_override: float | None, device: torch.device, seed: int) -> None:
        kinds = [spec.for_dim(i) for i in range(n)]
        self.std = torch.tensor(
            [(k.std if std_override is None else std_override) if isinstance(k, NormalNoise) else 0.0 for k in kinds],
            device=device,
        )
        self.label_dims = [i for i, k in enumerate(kinds) if isinstance(k, LabelNoise)]
        self.label_probs = [torch.tensor(kinds[i].probs, device=device) for i in self.label_dims]
        self.gen = torch.Generator(device=device).manual_seed(seed)

    def __call__(self, s: torch.Tensor) -> torch.Tensor:
        out = s + self.std * torch.randn(s.shape, generator=self.gen, device=s.device)
        for i, probs in zip(self.label_dims, self.label_probs, strict=True):
            nu = torch.multinomial(probs, len(s), replacement=True, generator=self.gen).to(s.dtype) - 1.0
            out[:, i] = torch.clamp(s[:, i] + nu, 0.0, 1.0)
        return out


def encoder_decoder(n: int, hidden: int, latent: int, slope: float = LEAKY_SLOPE, init: Init = "torch") -> nn.Module:
    """R: a three-layer MLP encoder and a three-layer MLP decoder, leaky ReLU, no dropout (Table 4)."""

    def act() -> nn.Module:
        return nn.LeakyReLU(slope)

    return initialise(nn.Sequential(
        nn.Linear(n, hidden), act(), nn.Linear(hidden, hidden), act(), nn.Linear(hidden, latent), act(),
        nn.Linear(latent, hidden), act(), nn.Linear(hidden, hidden), act(), nn.Linear(hidden, n),
    ), init)


def lsgan_d_loss(d_true: torch.Tensor, d_fake: torch.Tensor) -> torch.Tensor:
    """Eq. (22): ½E[(D(x) − 1)²] + ½E[D(x̃)²]."""
    return 0.5 * ((d_true - 1) ** 2).mean() + 0.5 * (d_fake**2).mean()


def lsgan_g_loss(d_fake: torch.Tensor) -> torch.Tensor:
    """Eq. (23): ½E[(D(x̃) − 1)²]."""
    return 0.5 * ((d_fake - 1) ** 2).mean()


def reconstruction(target: torch.Tensor, fake: torch.Tensor, norm: str) -> torch.Tensor:
    """Eqs. (24–25), one term: E‖s* − R(s* + ν)‖₂ (or its square)."""
    sq = ((target - fake) ** 2).sum(dim=1)
    return (sq if norm == "squared" else torch.sqrt(sq + 1e-12)).mean()


_Standardise = Standardise  # the name the rewards saved before it moved to methods.nets unpickle by


RESOLVED = (
    "`d_is_probability` (D in Eqs. 22–23 is σ(logit))",
    "`rec_norm` (Eq. 24's ‖·‖₂ unsquared, per sample)",
    "`rec_weight` (1)",
    "dropout as drop probability after each layer",
    "`gen_hidden`/`gen_latent` (encoder and decoder are three-layer MLPs of unstated width)",
    "one noise draw shared by R2 and R3",
    "D step before G step",
    "f in eval mode once frozen (`f_dropout_in_stage2`)",
    "`normalize_obs` (off: raw observations)",
    "the leaky-ReLU slope (`leaky_slope`: PyTorch's default 0.01 here; the paper names none; Chainer, which the "
    "paper's RL library was built on, defaults to 0.2)",
    "the initialisation (`init`: PyTorch's default; Chainer's is LeCun-normal with zero biases)",
)
"""The ambiguities the paper leaves open, each with the config field that resolves it."""
AMBIGUITIES = ("Ambiguities the paper leaves open, each resolved by a named config field (listed in the report): "
               + ", ".join(RESOLVED[:-1]) + " and " + RESOLVED[-1] + ".")


@register
class SoloIRL:
    name = "solo-irl"
    needs = frozenset({"expert_states"})
    returns = "reward"
    config_cls = SoloIRLConfig
    description = "SOLO-IRL (Algorithm 1): LMDP IRL with adversarial one-class classification, expert states only"
    report = ReportInfo("lmdp", order=10, paper_row="SOLO-IRL", generators=True, ambiguities=AMBIGUITIES,
                        proposed=True,
                        dispersion_metric="fake_std_over_expert_std_stage1")

    def fit(self, task: Task, cfg: SoloIRLConfig, seed: int, log: RunLog) -> Learned:
        dev = task.device
        torch.manual_seed(seed)
        obs, next_obs = task.demos.obs, task.demos.next_obs
        n = obs.shape[1]
        task.spec.noise.check(n, task.spec.env_id)
        sampler = ExpertSampler(obs, next_obs, dev, seed)

        def disc(net: nn.Module) -> nn.Module:
            if not cfg.normalize_obs:
                return net
            return nn.Sequential(Standardise.of(np.concatenate([obs, next_obs])), net)

        def prob(logit: torch.Tensor) -> torch.Tensor:
            logit = logit.float()
            return torch.sigmoid(logit) if cfg.d_is_probability else logit

        noisy = Noise(task.spec.noise, n, cfg.noise_std, dev, seed + 1)
        steps1 = cfg.epochs_stage1 * cfg.steps_per_epoch_stage1
        steps2 = cfg.epochs_stage2 * cfg.steps_per_epoch_stage2
        totals = {"stage1": steps1, "stage2": steps2}
        ckpt = Checkpoint(task.workdir / "solo_irl.pt" if task.workdir else None, cfg.checkpoint_every,
                          {"sampler": sampler.gen, "noise": noisy.gen}, cfg.leaky_slope)

        def generator() -> nn.Module:
            return encoder_decoder(n, cfg.gen_hidden, cfg.gen_latent, cfg.leaky_slope, cfg.init).to(dev)

        def generate(net: nn.Module, s_in: torch.Tensor) -> torch.Tensor:
            """A generator's fakes (Eqs. 19–21), or with `fakes = "noisy_input"` the noisy input itself."""
            return net(s_in).float() if cfg.fakes == "generator" else s_in

        def generator_step(opt: torch.optim.Optimizer, d_gen: torch.Tensor, loss_rec: torch.Tensor) -> torch.Tensor:
            loss = cfg.adv_weight * lsgan_g_loss(d_gen) + cfg.rec_weight * loss_rec  # Eq. (23) + (24)/(25)
            if cfg.fakes == "generator":  # without a generator there is nothing to train
                descend(opt, loss)
            return loss

        # ---- Stage 1: D1 = σ(f(s)) against G1 = R1 (Algorithm 1, lines 1–8) ----
        f = disc(lmdp_net(n, cfg)).to(dev)
        r1 = generator()
        opt_f = adam(f.parameters(), cfg, lr=cfg.lr_f)
        opt_r1 = adam(r1.parameters(), cfg, lr=cfg.lr_gen)
        stage1 = {"f": f, "r1": r1, "opt_f": opt_f, "opt_r1": opt_r1}
        for step in range(ckpt.resume("stage1", stage1, log), steps1):
            s_true, _ = sampler.sample(cfg.batch_size)
            s_in = noisy(s_true)
            with autocast(dev, cfg.amp):
                s_fake = generate(r1, s_in)  # Eq. (19)
                fakes = torch.cat([s_fake.detach(), s_in]) if cfg.noisy_negatives else s_fake.detach()
                d_true, d_fake = prob(f(s_true).squeeze(-1)), prob(f(fakes).squeeze(-1))
            loss_d = lsgan_d_loss(d_true, d_fake)  # Eq. (22)
            descend(opt_f, loss_d)
            with autocast(dev, cfg.amp), without_weight_grads(f):
                d_gen = prob(f(s_fake).squeeze(-1))
            loss_rec = reconstruction(s_true, s_fake, cfg.rec_norm)  # Eq. (24)
            loss_g = generator_step(opt_r1, d_gen, loss_rec)
            if step % cfg.log_every == 0 or step == steps1 - 1:
                log.log(step, stage1_d_true=d_true.mean().item(), stage1_d_fake=d_fake.mean().item(),
                        stage1_loss_d=loss_d.item(), stage1_loss_g=loss_g.item(), stage1_rec=loss_rec.item())
            ckpt.step("stage1", step + 1, totals, stage1, log)

        # ---- Stage 2: f frozen; D2 = σ(f + r̃ + γṼ' − Ṽ) against G2 = (R2, R3) (lines 9–18) ----
        f.requires_grad_(False)  # line 11: disable f updates
        f.train(cfg.f_dropout_in_stage2)  # and, as written, its dropout (the ablation leaves it on)
        f_d2 = cast_once(f) if cfg.amp == "bf16" else f
        r = disc(lmdp_net(n, cfg)).to(dev)
        v = disc(lmdp_net(n, cfg)).to(dev)
        r2 = generator()
        r3 = generator()
        opt_d2 = adam([{"params": r.parameters(), "lr": cfg.lr_r}, {"params": v.parameters(), "lr": cfg.lr_v}], cfg)
        opt_g2 = adam([*r2.parameters(), *r3.parameters()], cfg, lr=cfg.lr_gen)
        stage2 = {"f": f, "r1": r1, "r": r, "v": v, "r2": r2, "r3": r3, "opt_d2": opt_d2, "opt_g2": opt_g2}
        for step in range(ckpt.resume("stage2", stage2, log), steps2):
            s_true, s_next_true = sampler.sample(cfg.batch_size)
            s_in = noisy(s_true)  # one draw of ν2 feeds both R2 and R3
            with autocast(dev, cfg.amp):
                # Eqs. (20), (21); without generators, the noisy states themselves
                s_fake = generate(r2, s_in)
                s_next_fake = r3(s_in).float() if cfg.fakes == "generator" else noisy(s_next_true)
                d_true = prob(d2_logit(f_d2, r, v, s_true, s_next_true, cfg.gamma))
                fake, fake_next = s_fake.detach(), s_next_fake.detach()
                if cfg.noisy_negatives:
                    fake, fake_next = torch.cat([fake, s_in]), torch.cat([fake_next, noisy(s_next_true)])
                d_fake = prob(d2_logit(f_d2, r, v, fake, fake_next, cfg.gamma))
            loss_d = lsgan_d_loss(d_true, d_fake)  # Eq. (22)
            descend(opt_d2, loss_d)
            with autocast(dev, cfg.amp), without_weight_grads(r, v):
                d_gen = prob(d2_logit(f_d2, r, v, s_fake, s_next_fake, cfg.gamma))
            loss_rec = reconstruction(s_true, s_fake, cfg.rec_norm) + reconstruction(
                s_next_true, s_next_fake, cfg.rec_norm
            )  # Eq. (25)
            loss_g = generator_step(opt_g2, d_gen, loss_rec)
            if step % cfg.log_every == 0 or step == steps2 - 1:
                log.log(step, stage2_d_true=d_true.mean().item(), stage2_d_fake=d_fake.mean().item(),
                        stage2_loss_d=loss_d.item(), stage2_loss_g=loss_g.item(), stage2_rec=loss_rec.item())
            ckpt.step("stage2", step + 1, totals, stage2, log)

        # Diagnostics: do the generators' fakes spread like the expert data, per dimension?
        with torch.no_grad():
            s_true, s_next_true = sampler.sample(min(cfg.batch_size, 4096))
            fakes = generate(r1, noisy(s_true))
            next_fakes = r3(noisy(s_true)) if cfg.fakes == "generator" else noisy(s_next_true)
            log.metrics["fake_std_over_expert_std_stage1"] = std_ratio(fakes, s_true)
            log.metrics["fake_spread_over_expert_spread_stage1"] = spread_ratio(fakes, s_true)
            log.metrics["fake_std_over_expert_std_stage2_next"] = std_ratio(next_fakes, s_next_true)
        log.metrics["noise_std"] = noisy.std.cpu().tolist()
        if cfg.reward_rule == "refined":  # ALOCC: score R(s), not s
            f, r, v = nn.Sequential(r1, f), nn.Sequential(r2, r), nn.Sequential(r2, v)
        return Learned(reward=StateReward(f, r, v, cfg.gamma, dev), reward_source=cfg.reward_source)


def std_ratio(fake: torch.Tensor, expert: torch.Tensor) -> list[float | None]:
    """Per dimension std(fake) / std(expert); None where the expert never varies (e.g. BipedalWalker's last lidar
    ray on flat ground), since the ratio is undefined there rather than huge."""
    ref = expert.std(0)
    ratio = fake.std(0) / ref.clamp_min(1e-12)
    return [x if r > 1e-6 else None for x, r in zip(ratio.tolist(), ref.tolist(), strict=True)]


def spread_ratio(fake: torch.Tensor, expert: torch.Tensor) -> float:
    """Mean standardised distance of the fakes from the expert mean ÷ the expert states' own: below 1 the
    generator shrinks toward the centre, and a discriminator can then call the periphery "real" (see the
    report's ρ distance)."""
    ref, x = expert.float().cpu().numpy(), fake.float().cpu().numpy()
    return float(distance_from(ref, x).mean() / distance_from(ref, ref).mean())


@dataclass(frozen=True)
class SoloIRLVariantConfig(SoloIRLConfig):
    noisy_negatives: bool = True
    reward_source: Literal["r", "shaped", "logit"] = "logit"


@register
class SoloIRLNoisyNegatives(SoloIRL):
    """Not the paper's method: the faithful SOLO-IRL with two named options switched on, reported beside it.

    Why: on the toy ring and on CartPole the faithful f and r̃ rank random-policy states *above* expert ones
    (the generator's fakes are shrunk toward the data's centre, so "further out" looks real). With the noisy
    inputs s* + ν as extra negatives, f learns the expert manifold (toy AUC 1.0); r̃ is then only the residual of
    Eq. (16), so RL trains on the whole D2 logit f + r̃ + γṼ' − Ṽ, as AIRL does.
    """

    name = "solo-irl-neg"
    config_cls = SoloIRLVariantConfig
    config_from = "solo-irl"
    """Budgets' solo-irl settings apply too (widths, steps), then any solo-irl-neg ones."""
    description = "Variant (not the paper): SOLO-IRL + noisy negatives, RL on the D2 logit"
    report = ReportInfo("lmdp", order=11, generators=True)


@dataclass(frozen=True)
class SoloIRLNormalisedConfig(SoloIRLConfig):
    normalize_obs: bool = True


@register
class SoloIRLNormalised(SoloIRL):
    """Not the paper's method: the faithful SOLO-IRL with one named option switched on, `normalize_obs` (the
    discriminators see states standardised by the expert's mean and std; the generators and their noise stay in
    raw units), reported beside it. RL still trains on r̃, as in the paper.

    Why: on raw Walker2d states f cannot resolve the dimensions whose expert std is small (two joint angles,
    std 0.018 and 0.007, against velocity stds of 0.5–6.1; the noise σ is 0.32), which are exactly where the
    generator's fakes err most (std 2.35× the expert's in one of them): f ends flat on the data (D ≈ 0.5) and
    rises away from it in the velocities (quick budget, seed 0: AUC of f 0.04). Standardised, those errors are
    many σ wide and f learns them (AUC 0.71).
    """

    name = "solo-irl-norm"
    config_cls = SoloIRLNormalisedConfig
    config_from = "solo-irl"
    """Budgets' solo-irl settings apply too (widths, steps), then any solo-irl-norm ones."""
    description = "Variant (not the paper): SOLO-IRL with standardised states in its discriminators"
    report = ReportInfo("lmdp", order=12, generators=True)
