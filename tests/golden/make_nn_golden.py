#!/usr/bin/python3
"""Writes tests/golden/nn_golden.safetensors: a small TD-MPC2-shaped graph run by PyTorch.

Run with Debian's torch (python3-torch; the pyenv python3 on PATH has no torch):
    /usr/bin/python3 tests/golden/make_nn_golden.py
The graph uses every op family of engine/nn: a 4-conv stack (k7 s2, k5 s2, k3 s2, k3 s1,
ReLU between) on 1x96x96 images, flatten, NormedLinear -> LayerNorm -> SimNorm, concat with
an action, a dynamics mlp (NormedLinear+Mish, dropout off) ending in SimNorm, an ensemble
of 3 Q mlps read out with two-hot soft cross-entropy, a policy head (slice, tanh, exp, log,
softplus, sigmoid) and an MSE consistency loss. It stores inputs, parameters (PyTorch
names and shapes; ensemble members stacked on a leading K axis as in TD-MPC2's Ensemble),
outputs, and gradients of the loss w.r.t. every parameter and the action input.
The fixture is float32, well under 1 MB. Needs only torch; writes safetensors by hand.
"""
import json
import os
import struct
import sys

import torch
import torch.nn as nn
import torch.nn.functional as F

torch.manual_seed(7)
torch.set_num_threads(1)
B, A, K, BINS, LAT, CH = 2, 4, 3, 11, 32, 8


class NormedLinear(nn.Linear):
    """TD-MPC2's NormedLinear: linear -> dropout -> layer norm -> activation."""

    def __init__(self, i, o, act, dropout=0.0):
        super().__init__(i, o)
        self.ln = nn.LayerNorm(o)
        self.act = act
        self.dropout = nn.Dropout(dropout) if dropout else None

    def forward(self, x):
        x = super().forward(x)
        if self.dropout:
            x = self.dropout(x)
        return self.act(self.ln(x))


class SimNorm(nn.Module):
    def forward(self, x):
        shp = x.shape
        return F.softmax(x.view(*shp[:-1], -1, 8), dim=-1).view(shp)


def mlp(i, hidden, o, act=None):
    dims = [i] + hidden + [o]
    layers = [NormedLinear(dims[k], dims[k + 1], nn.Mish()) for k in range(len(dims) - 2)]
    layers.append(NormedLinear(dims[-2], dims[-1], act) if act else nn.Linear(dims[-2], dims[-1]))
    return nn.Sequential(*layers)


def init_linear(m):
    # TD-MPC2 init: every Linear N(0, 0.02), bias 0; here biases get small values too so
    # their gradients are exercised by non-trivial numbers.
    if isinstance(m, nn.Linear):
        nn.init.normal_(m.weight, 0.0, 0.2)
        nn.init.normal_(m.bias, 0.0, 0.1)
    if isinstance(m, nn.LayerNorm):
        nn.init.normal_(m.weight, 1.0, 0.1)
        nn.init.normal_(m.bias, 0.0, 0.1)


conv = nn.Sequential(nn.Conv2d(1, CH, 7, stride=2), nn.ReLU(), nn.Conv2d(CH, CH, 5, stride=2),
                     nn.ReLU(), nn.Conv2d(CH, CH, 3, stride=2), nn.ReLU(),
                     nn.Conv2d(CH, 4, 3, stride=1))
proj = mlp(4 * 8 * 8, [], LAT, SimNorm())
dyn = mlp(LAT + A, [32], LAT, SimNorm())
qs = [mlp(LAT + A, [32, 32], BINS) for _ in range(K)]
pi = mlp(LAT, [32], 2 * A)
for m in [proj, dyn, pi] + qs:
    m.apply(init_linear)

img = (torch.rand(B, 1, 96, 96) - 0.5)
act_in = (torch.rand(B, A) * 2 - 1).requires_grad_(True)
eps = torch.randn(B, A)
z_target = F.softmax(torch.randn(B, LAT // 8, 8), -1).view(B, LAT)
# Two-hot targets: weight w on bin k, 1-w on bin k+1 (one per sample, shared by members).
twohot = torch.zeros(B, BINS)
for b, (k, w) in enumerate([(3, 0.25), (7, 0.6)]):
    twohot[b, k], twohot[b, k + 1] = 1 - w, w

feat = conv(img).flatten(1)                        # [B, 256]
z = proj(feat)                                     # [B, 32], SimNorm
za = torch.cat([z, act_in], dim=1)
z1 = dyn(za)
q = torch.cat([m(za) for m in qs], dim=1)          # [B, K*BINS], members side by side
ce = torch.stack([-(twohot * F.log_softmax(q[:, k * BINS:(k + 1) * BINS], -1)).sum(-1)
                  for k in range(K)], 1)           # [B, K]
loss_q = ce.mean()
loss_cons = F.mse_loss(z1, z_target)
po = pi(z)
mu, raw = po[:, :A], po[:, A:]
log_std = -10 + 0.5 * 12 * (torch.tanh(raw) + 1)
u = mu + torch.exp(log_std) * eps
a_pi = torch.tanh(u)
loss_pi = torch.log(1 - a_pi.pow(2) + 1e-6).mean() + F.softplus(u).mean() + torch.sigmoid(mu).mean()
loss = 20 * loss_cons + 0.1 * loss_q + loss_pi
loss.backward()

tensors = {}


def put(name, t):
    tensors[name] = t.detach().to(torch.float32).contiguous()


for prefix, mod in [("conv.", conv), ("proj.", proj), ("dyn.", dyn), ("pi.", pi)]:
    for n, p in mod.named_parameters():
        put("param." + prefix + n, p)
        put("grad." + prefix + n, p.grad)
for n, _ in qs[0].named_parameters():
    put("param.q." + n, torch.stack([dict(m.named_parameters())[n] for m in qs]))
    put("grad.q." + n, torch.stack([dict(m.named_parameters())[n].grad for m in qs]))
put("in.img", img.view(B, -1))
put("in.action", act_in)
put("in.eps", eps)
put("in.z_target", z_target)
put("in.twohot", twohot)
put("out.feat", feat)
put("out.z", z)
put("out.z1", z1)
put("out.q", q)
put("out.ce", ce)
put("out.a_pi", a_pi)
put("out.losses", torch.stack([loss_cons, loss_q, loss_pi, loss]).view(1, 4))
put("grad.in.action", act_in.grad)

# safetensors by hand (format: u64 header length, JSON header, little-endian data).
names = sorted(tensors)
header, blobs, offset = {}, [], 0
for n in names:
    data = tensors[n].numpy().astype("<f4").tobytes()
    header[n] = {"dtype": "F32", "shape": list(tensors[n].shape),
                 "data_offsets": [offset, offset + len(data)]}
    blobs.append(data)
    offset += len(data)
header["__metadata__"] = {"generator": "tests/golden/make_nn_golden.py",
                          "torch": torch.__version__}
h = json.dumps(header, separators=(",", ":")).encode()
h += b" " * ((8 - (8 + len(h)) % 8) % 8)
out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "nn_golden.safetensors")
tmp = out + ".tmp"
with open(tmp, "wb") as f:
    f.write(struct.pack("<Q", len(h)))
    f.write(h)
    for blob in blobs:
        f.write(blob)
os.replace(tmp, out)
print(f"wrote {out}: {len(names)} tensors, {os.path.getsize(out)} bytes, loss {loss.item():.6f}")
sys.exit(0)
