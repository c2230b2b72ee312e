#!/usr/bin/python3
"""Golden fixture for the agent layer: one full TD-MPC2 update and one planner value
estimate, computed by an independent PyTorch implementation written from
../shared/docs/tdmpc2.md (sections 2-5) with our fused encoder (DESIGN.md).

Every random draw (shift offsets, policy noise, Q pairs, dropout masks) is generated here
with numpy and stored in the fixture, so the C++ side replays exactly the same step.
The config is tiny (the same code path serves the 5M preset) to keep the fixture small.

Run with Debian's torch:  /usr/bin/python3 tests/golden/make_tdmpc2_golden.py
Writes tests/golden/tdmpc2_golden.safetensors (stdlib + numpy safetensors writer below).
"""
import json
import math
import os
import struct

import numpy as np
import torch
import torch.nn.functional as F

torch.set_num_threads(1)
torch.manual_seed(0)

BASE_CFG = dict(preset="1M", action_dim=2, prop_dim=5, use_depth=True, image_size=48,
                num_channels=16, enc_dim=16, mlp_dim=16, latent_dim=16, num_q=3, simnorm_dim=8,
                dropout=0.25, num_bins=101, vmin=-10.0, vmax=10.0, batch_size=4, horizon=3,
                lr=1e-3, enc_lr_scale=0.3, grad_clip_norm=0.5, rho=0.5, tau=0.1,
                consistency_coef=20.0, reward_coef=0.1, value_coef=0.1, termination_coef=1.0,
                entropy_coef=1e-2, log_std_min=-10.0, log_std_max=2.0, discount=0.9, shift_pad=3,
                num_samples=8, num_pi_trajs=2, num_elites=4, buffer_capacity=100)


def run(overrides, seed):
    """One fixture case: parameters, batch, draws, planner values and one update."""
    rng = np.random.default_rng(seed)

    CFG = dict(BASE_CFG, **overrides)
    EPISODIC = CFG.get("episodic", False)
    A, P, S, C = CFG["action_dim"], CFG["prop_dim"], CFG["image_size"], CFG["num_channels"]
    E, M, L, K, V = CFG["enc_dim"], CFG["mlp_dim"], CFG["latent_dim"], CFG["num_q"], CFG["simnorm_dim"]
    NB, B, H = CFG["num_bins"], CFG["batch_size"], CFG["horizon"]
    PAD = CFG["shift_pad"]
    KS, ST = [7, 5, 3, 3], [2, 2, 2, 1]
    sz = S
    for k, s in zip(KS, ST):
        sz = (sz - k) // s + 1
    FEAT = C * sz * sz

    # ---------------- parameters (names as in docs/checkpoint-format.md) ----------------
    params = {}          # name -> torch leaf
    order = []


    def add(name, shape, kind):
        if kind == "w":
            v = rng.normal(0.0, 0.3, shape)
        elif kind == "b":
            v = rng.normal(0.0, 0.1, shape)
        elif kind == "g":
            v = 1.0 + rng.normal(0.0, 0.1, shape)
        else:
            raise ValueError(kind)
        params[name] = torch.tensor(v, dtype=torch.float32, requires_grad=True)
        order.append(name)


    def add_mlp(prefix, dims, ln_last):
        for i in range(len(dims) - 1):
            add(f"{prefix}{i}.weight", (dims[i + 1], dims[i]), "w")
            add(f"{prefix}{i}.bias", (dims[i + 1],), "b")
            if i + 2 < len(dims) or ln_last:
                add(f"{prefix}{i}.ln.weight", (dims[i + 1],), "g")
                add(f"{prefix}{i}.ln.bias", (dims[i + 1],), "b")


    cin = 1
    for l in range(4):
        add(f"encoder.depth.conv{l}.weight", (C, cin, KS[l], KS[l]), "w")
        add(f"encoder.depth.conv{l}.bias", (C,), "b")
        cin = C
    add_mlp("encoder.prop.", [P, E, FEAT], True)
    add_mlp("encoder.fuse.", [FEAT, E, L], True)
    add_mlp("dynamics.", [L + A, M, M, L], True)
    add_mlp("reward.", [L + A, M, M, NB], False)
    for k in range(K):
        add_mlp(f"q.{k}.", [L + A, M, M, NB], False)
    add_mlp("pi.", [L, M, M, 2 * A], False)
    for k in range(K):
        add_mlp(f"target_q.{k}.", [L + A, M, M, NB], False)
    if EPISODIC:  # drawn last, so the draws above do not depend on the flag
        add_mlp("termination.", [L, M, M, 1], False)
    init = {n: p.detach().clone() for n, p in params.items()}

    model_names = [n for n in order if not n.startswith("pi.") and not n.startswith("target_q.")]
    enc_names = [n for n in model_names if n.startswith("encoder.")]
    pi_names = [n for n in order if n.startswith("pi.")]
    tq_names = [n for n in order if n.startswith("target_q.")]


    # ---------------- building blocks (tdmpc2.md 2.1) ----------------
    def simnorm(x):
        shp = x.shape
        return F.softmax(x.reshape(*shp[:-1], -1, V), dim=-1).reshape(shp)


    def mlp(prefix, x, nlayers, last_act, pv=None, mask=None):
        pv = pv or params
        for i in range(nlayers):
            x = F.linear(x, pv[f"{prefix}{i}.weight"], pv[f"{prefix}{i}.bias"])
            if i == 0 and mask is not None:
                x = x * mask
            last = i == nlayers - 1
            if not last or last_act is not None:
                x = F.layer_norm(x, (x.shape[-1],), pv[f"{prefix}{i}.ln.weight"],
                                 pv[f"{prefix}{i}.ln.bias"], eps=1e-5)
                act = last_act if last else "mish"
                x = F.mish(x) if act == "mish" else simnorm(x)
        return x


    def shift(img, sh):
        # img (N, S, S); sh (N, 2) = (sx, sy) in [0, 2 PAD]: replicate-pad then integer crop.
        n = img.shape[0]
        img = img.reshape(n, S, S)
        out = torch.empty_like(img)
        idx = torch.arange(S)
        for i in range(n):
            ys = torch.clamp(idx + int(sh[i, 1]) - PAD, 0, S - 1)
            xs = torch.clamp(idx + int(sh[i, 0]) - PAD, 0, S - 1)
            out[i] = img[i][ys][:, xs]
        return out.reshape(n, S * S)


    def encode(depth, prop):
        x = depth.reshape(-1, 1, S, S)
        for l in range(4):
            x = F.conv2d(x, params[f"encoder.depth.conv{l}.weight"], params[f"encoder.depth.conv{l}.bias"],
                         stride=ST[l])
            if l < 3:
                x = F.relu(x)
        fd = simnorm(x.flatten(1))
        fp = mlp("encoder.prop.", prop, 2, "simnorm")
        return mlp("encoder.fuse.", fd + fp, 2, "simnorm")


    def pi_sample(z, eps, pv=None):
        out = mlp("pi.", z, 3, None, pv)
        mu, x = out[..., :A], out[..., A:]
        ls = CFG["log_std_min"] + 0.5 * (CFG["log_std_max"] - CFG["log_std_min"]) * (torch.tanh(x) + 1)
        return torch.tanh(mu + torch.exp(ls) * eps), ls


    BINS = torch.linspace(CFG["vmin"], CFG["vmax"], NB)


    def symlog(x):
        return torch.sign(x) * torch.log1p(torch.abs(x))


    def symexp(x):
        return torch.sign(x) * (torch.exp(torch.abs(x)) - 1)


    def decode(logits):
        return symexp((F.softmax(logits, -1) * BINS).sum(-1))


    def two_hot(x):
        y = torch.clamp(symlog(x), CFG["vmin"], CFG["vmax"])
        pos = (y - CFG["vmin"]) / ((CFG["vmax"] - CFG["vmin"]) / (NB - 1))
        k = torch.floor(pos).long()
        w = pos - k
        w = torch.where(k >= NB - 1, torch.zeros_like(w), w)
        k = torch.clamp(k, 0, NB - 1)
        p = torch.zeros(*x.shape, NB)
        p.scatter_(-1, k.unsqueeze(-1), (1 - w).unsqueeze(-1))
        p.scatter_add_(-1, torch.clamp(k + 1, max=NB - 1).unsqueeze(-1), (w * (k + 1 <= NB - 1)).unsqueeze(-1))
        return p


    def soft_ce(logits, x):
        return -(two_hot(x) * F.log_softmax(logits, -1)).sum(-1)


    # ---------------- batch and every random draw ----------------
    depth = torch.tensor(rng.uniform(-0.5, 0.5, (H + 1, B, S * S)), dtype=torch.float32)
    prop = torch.tensor(rng.normal(0, 1, (H + 1, B, P)), dtype=torch.float32)
    action = torch.tensor(rng.uniform(-1, 1, (H, B, A)), dtype=torch.float32)
    reward = torch.tensor(rng.uniform(-3, 3, (H, B)), dtype=torch.float32)
    term = torch.zeros(H, B)
    shifts = rng.integers(0, 2 * PAD + 1, (H + 1, B, 2)).astype(np.int32)
    eps_td = torch.tensor(rng.normal(0, 1, (H, B, A)), dtype=torch.float32)
    td_pair = rng.permutation(K)[:2].astype(np.int32)
    keep = 1.0 / (1.0 - CFG["dropout"])
    mask_val = torch.tensor((rng.uniform(0, 1, (K, H * B, M)) >= CFG["dropout"]) * keep, dtype=torch.float32)
    eps_pi = torch.tensor(rng.normal(0, 1, (H + 1, B, A)), dtype=torch.float32)
    pi_pair = rng.permutation(K)[:2].astype(np.int32)
    mask_pi = torch.tensor((rng.uniform(0, 1, (2, (H + 1) * B, M)) >= CFG["dropout"]) * keep, dtype=torch.float32)

    # ---------------- planner value estimate (before the update) ----------------
    NE, NS = 2, CFG["num_samples"]
    plan_z = simnorm(torch.tensor(rng.normal(0, 2, (NE, L)), dtype=torch.float32))
    plan_actions = torch.tensor(rng.uniform(-1, 1, (H, NE * NS, A)), dtype=torch.float32)
    plan_eps = torch.tensor(rng.normal(0, 1, (NE * NS, A)), dtype=torch.float32)
    plan_pair = rng.permutation(K)[:2].astype(np.int32)
    if EPISODIC:
        term = torch.tensor(rng.uniform(0, 1, (H, B)) < 0.3, dtype=torch.float32)
    with torch.no_grad():
        z = plan_z.repeat_interleave(NS, 0)
        G, disc = torch.zeros(NE * NS), 1.0
        alive = torch.ones(NE * NS)  # episodic: 0 once sigmoid(termination(z_{t+1})) > 0.5
        for t in range(H):
            za = torch.cat([z, plan_actions[t]], -1)
            G = G + disc * alive * decode(mlp("reward.", za, 3, None))
            z = mlp("dynamics.", za, 3, "simnorm")
            if EPISODIC:
                ended = (torch.sigmoid(mlp("termination.", z, 3, None)[:, 0]) > 0.5).float()
                alive = alive * (1 - ended)
            disc *= CFG["discount"]
        a, _ = pi_sample(z, plan_eps)
        za = torch.cat([z, a], -1)
        q = 0.5 * (decode(mlp(f"q.{plan_pair[0]}.", za, 3, None)) + decode(mlp(f"q.{plan_pair[1]}.", za, 3, None)))
        plan_values = G + disc * alive * q
        plan_alive = float(alive.mean())

    # ---------------- one update (tdmpc2.md section 4) ----------------
    gamma, rho = CFG["discount"], CFG["rho"]
    with torch.no_grad():
        nd = torch.stack([shift(depth[t + 1], shifts[t + 1]) for t in range(H)])
        next_z = encode(nd.reshape(H * B, -1), prop[1:].reshape(H * B, P)).reshape(H, B, L)
        a_td, _ = pi_sample(next_z, eps_td)
        za = torch.cat([next_z, a_td], -1)
        tq = torch.min(decode(mlp(f"target_q.{td_pair[0]}.", za, 3, None)),
                       decode(mlp(f"target_q.{td_pair[1]}.", za, 3, None)))
        td = reward + gamma * (1 - term) * tq

    z = encode(shift(depth[0], shifts[0]), prop[0])
    zs = [z]
    cons = 0.0
    for t in range(H):
        z = mlp("dynamics.", torch.cat([z, action[t]], -1), 3, "simnorm")
        cons = cons + rho ** t * F.mse_loss(z, next_z[t])
        zs.append(z)
    _zs = torch.stack(zs[:-1])
    za = torch.cat([_zs, action], -1)
    rew_logits = mlp("reward.", za, 3, None)
    rew_loss, val_loss = 0.0, 0.0
    for t in range(H):
        rew_loss = rew_loss + rho ** t * soft_ce(rew_logits[t], reward[t]).mean()
    for k in range(K):
        ql = mlp(f"q.{k}.", za, 3, None, mask=mask_val[k].reshape(H, B, M))
        for t in range(H):
            val_loss = val_loss + rho ** t * soft_ce(ql[t], td[t]).mean()
    cons, rew_loss, val_loss = cons / H, rew_loss / H, val_loss / (H * K)
    total = CFG["consistency_coef"] * cons + CFG["reward_coef"] * rew_loss + CFG["value_coef"] * val_loss
    term_loss = torch.zeros(())
    if EPISODIC:  # BCE with logits on the rolled-out z_1..z_H, plain mean over H x B
        term_logits = mlp("termination.", torch.stack(zs[1:]), 3, None)[..., 0]
        term_loss = F.binary_cross_entropy_with_logits(term_logits, term)
        total = total + CFG["termination_coef"] * term_loss
    total.backward()
    model_grads = {n: params[n].grad.detach().clone() for n in model_names}
    model_params = [params[n] for n in model_names]
    grad_norm = torch.nn.utils.clip_grad_norm_(model_params, CFG["grad_clip_norm"])
    opt = torch.optim.Adam([{"params": [params[n] for n in enc_names], "lr": CFG["lr"] * CFG["enc_lr_scale"]},
                            {"params": [params[n] for n in model_names if n not in enc_names]}],
                           lr=CFG["lr"], betas=(0.9, 0.999), eps=1e-8)
    opt.step()

    # policy step on the detached latents, through the updated Q (no parameter gradient).
    Z = torch.stack(zs).detach()
    a_pi, ls = pi_sample(Z, eps_pi)
    frozen = {n: p.detach() for n, p in params.items()}
    zaa = torch.cat([Z, a_pi], -1)
    mp = mask_pi.reshape(2, H + 1, B, M)
    q = 0.5 * (decode(mlp(f"q.{pi_pair[0]}.", zaa, 3, None, frozen, mp[0])) +
               decode(mlp(f"q.{pi_pair[1]}.", zaa, 3, None, frozen, mp[1])))
    q0 = torch.sort(q[0].detach())[0]


    def perc(x, p):
        pos = p * (len(x) - 1) / 100.0
        lo = int(math.floor(pos)); hi = min(lo + 1, len(x) - 1); w = pos - lo
        return (1 - w) * x[lo] + w * x[hi]


    scale = 1.0 + CFG["tau"] * (max(float(perc(q0, 95) - perc(q0, 5)), 1.0) - 1.0)
    lg = (-0.5 * eps_pi ** 2 - ls - 0.5 * math.log(2 * math.pi)).sum(-1)
    hs = -A * lg
    rho_t = torch.tensor([rho ** t for t in range(H + 1)])
    J = ((-(CFG["entropy_coef"] * hs + q / scale)).mean(-1) * rho_t).mean()
    J.backward()
    pi_grads = {n: params[n].grad.detach().clone() for n in pi_names}
    pi_norm = torch.nn.utils.clip_grad_norm_([params[n] for n in pi_names], CFG["grad_clip_norm"])
    popt = torch.optim.Adam([params[n] for n in pi_names], lr=CFG["lr"], betas=(0.9, 0.999), eps=1e-5)
    popt.step()
    with torch.no_grad():
        for k in range(K):
            for n in [x for x in tq_names if x.startswith(f"target_q.{k}.")]:
                src = params[n.replace("target_q.", "q.", 1)]
                params[n].add_(CFG["tau"] * (src - params[n]))

    stats = dict(consistency_loss=float(cons), reward_loss=float(rew_loss), value_loss=float(val_loss),
                 termination_loss=float(term_loss), plan_alive=plan_alive,
                 total_loss=float(total), grad_norm=float(grad_norm), pi_loss=float(J),
                 pi_grad_norm=float(pi_norm), pi_scale=scale)
    print(json.dumps(stats, indent=1))

    # ---------------- write the fixture ----------------
    out = {}
    for n in order:
        out["init." + n] = init[n].numpy()
        out["after." + n] = params[n].detach().numpy()
    for n, g in model_grads.items():
        out["grad." + n] = g.numpy()
    for n, g in pi_grads.items():
        out["grad." + n] = g.numpy()
    out.update({"batch.depth": depth.numpy(), "batch.prop": prop.numpy(), "batch.action": action.numpy(),
                "batch.reward": reward.numpy(), "batch.term": term.numpy(), "noise.shift": shifts, "noise.eps_td": eps_td.numpy(),
                "noise.td_pair": td_pair, "noise.mask_val": mask_val.numpy(), "noise.eps_pi": eps_pi.numpy(),
                "noise.pi_pair": pi_pair, "noise.mask_pi": mask_pi.numpy(), "plan.z": plan_z.numpy(),
                "plan.actions": plan_actions.numpy(), "plan.eps": plan_eps.numpy(),
                "plan.pair": plan_pair, "plan.values": plan_values.numpy()})

    return out, stats, CFG


def save_safetensors(path, tensors, metadata):
    names = {np.dtype("float32"): "F32", np.dtype("int32"): "I32"}
    header, blobs, off = {"__metadata__": metadata}, [], 0
    for name in sorted(tensors):
        a = np.ascontiguousarray(tensors[name])
        b = a.astype(a.dtype.newbyteorder("<")).tobytes()
        header[name] = {"dtype": names[a.dtype], "shape": list(a.shape), "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * ((8 - (8 + len(h)) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(h)) + h + b"".join(blobs))


# Case 1: the default (non-episodic) model, 16 channels (the direct conv kernels).
# Case 2 (keys "ep.*"): episodic, with terminations in the batch: termination head and its
# BCE loss, gamma (1 - term) TD targets, planner masking.
out, stats, cfg = run({}, 12345)
ep_out, ep_stats, ep_cfg = run({"episodic": True}, 1)  # seed 1: 31% of planner samples stay alive
print(json.dumps(ep_stats, indent=1))
out.update({"ep." + k: v for k, v in ep_out.items()})
path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "tdmpc2_golden.safetensors")
save_safetensors(path, out, {"config": json.dumps(cfg), "stats": json.dumps(stats),
                             "ep.config": json.dumps(ep_cfg), "ep.stats": json.dumps(ep_stats)})
print("wrote", path, os.path.getsize(path), "bytes")
