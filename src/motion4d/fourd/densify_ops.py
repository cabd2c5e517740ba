"""Mechanics of adaptive density control: tensor and optimiser-state surgery.

These functions change the set of Gaussians held in a parameter dict (every tensor
with the Gaussians along dimension 0, as in `motion4d.fourd.Gaussians.params`) and
keep a torch Adam optimiser consistent with it: each parameter group holds exactly one
of the tensors, the new leaves replace the old ones in their groups, surviving
Gaussians keep their Adam moments and new ones start at zero ([1]_, section 5.2; the
optimiser bookkeeping follows gsplat's ``ops`` module, [2]_). *When* to call them is
the policy of `motion4d.fourd.densify.DensifyStrategy`.

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4), 2023.
.. [2] V. Ye et al., "gsplat: An Open-Source Library for Gaussian Splatting",
   arXiv:2409.06765, 2024.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from motion4d.fourd.gaussians import logit
from motion4d.fourd.projection import quat_to_rotmat

__all__ = ["grow", "prune", "replace_params", "reset_opacity"]


def replace_params(
    params: dict[str, Tensor],
    optimizer: torch.optim.Optimizer | None,
    new: dict[str, Tensor],
    src: Tensor,
) -> None:
    """Swap every tensor of `params` for its row-edited version in `new`, in place.

    Parameters
    ----------
    params : dict of Tensor
        Leaves with the Gaussians along dimension 0; updated in place.
    optimizer : torch.optim.Optimizer or None
        Adam-like optimiser holding (some of) the leaves, one per parameter group.
    new : dict of Tensor
        The new values, same keys, M rows each.
    src : Tensor of shape (M,), int64
        Row of the old tensors each new row came from, or -1 for a new Gaussian
        (its optimiser moments start at zero).
    """
    groups = {}
    if optimizer is not None:
        for pg in optimizer.param_groups:
            for i, p in enumerate(pg["params"]):
                groups[id(p)] = (pg, i)
    ok = src >= 0
    for k, val in new.items():
        old = params[k]
        leaf = val.detach().clone().requires_grad_(old.requires_grad)
        if id(old) in groups:
            pg, i = groups[id(old)]
            pg["params"][i] = leaf
            st = optimizer.state.pop(old, None)
            if st:
                for key, buf in list(st.items()):
                    if torch.is_tensor(buf) and buf.shape == old.shape:
                        nb = torch.zeros_like(leaf)
                        nb[ok] = buf[src[ok]]
                        st[key] = nb
                optimizer.state[leaf] = st
        params[k] = leaf


def prune(params: dict[str, Tensor], optimizer: torch.optim.Optimizer | None, keep: Tensor) -> None:
    """Keep only the Gaussians where the boolean mask `keep` is True."""
    idx = keep.nonzero()[:, 0]
    with torch.no_grad():
        new = {k: v.detach()[idx] for k, v in params.items()}
    replace_params(params, optimizer, new, idx)


def grow(
    params: dict[str, Tensor],
    optimizer: torch.optim.Optimizer | None,
    clone: Tensor,
    split: Tensor,
    *,
    split_factor: float = 1.6,
    generator: torch.Generator | None = None,
    rotation: Callable[[dict[str, Tensor], Tensor], Tensor] | None = None,
    extra_means: str | None = None,
) -> None:
    """Clone and split Gaussians ([1]_, section 5.2).

    A cloned Gaussian gets an identical copy. A split one is replaced by two samples of
    itself (drawn from the Gaussian in its own frame), their scales divided by
    `split_factor`; every other per-Gaussian tensor is copied to both.

    Parameters
    ----------
    params : dict of Tensor
        Needs ``means`` (N, 3), ``scales`` (N, 3) log-scales and ``quats`` (N, 4).
    optimizer : torch.optim.Optimizer or None
    clone, split : Tensor of shape (N,), bool
    split_factor : float, default 1.6
    generator : torch.Generator, optional
        For the positions of the split children.
    rotation : callable, optional
        ``rotation(params, idx)`` gives the (M, D, D) rotations of the Gaussians `idx`,
        whose means and scales have D components; default the 3D rotations of ``quats``
        (a 4D model passes its space-time rotation).
    extra_means : str, optional
        Name of a leaf holding the trailing components of the means (a 4D model that
        keeps its temporal means in their own leaf, so that they get their own Adam
        rate): the split offsets beyond the width of ``means`` are added to it.
    """
    if rotation is None:
        rotation = _quat_rotations
    with torch.no_grad():
        cidx = clone.nonzero()[:, 0]
        sidx = split.nonzero()[:, 0]
        keep = (~split).nonzero()[:, 0]
        scales = torch.exp(params["scales"].detach()[sidx]).repeat(2, 1)
        rot = rotation(params, sidx).repeat(2, 1, 1)
        z = torch.randn(scales.shape, generator=generator, dtype=scales.dtype)
        offs = (rot @ (z * scales)[..., None])[..., 0]
        width = params["means"].shape[1]
        new = {}
        for k, v in params.items():
            v = v.detach()
            parts = [v[keep], v[cidx]]
            if k == "means":
                parts.append(v[sidx].repeat(2, 1) + offs[:, :width])
            elif k == extra_means:
                parts.append(v[sidx].repeat(2, 1) + offs[:, width:])
            elif k == "scales":
                parts.append(v[sidx].repeat(2, 1) - torch.log(torch.tensor(float(split_factor))))
            else:
                parts.append(v[sidx].repeat(2, *(1,) * (v.ndim - 1)))
            new[k] = torch.cat(parts)
        src = torch.cat([keep, cidx, torch.full((2 * len(sidx),), -1, dtype=torch.long)])
    replace_params(params, optimizer, new, src)


def _quat_rotations(params: dict[str, Tensor], idx: Tensor) -> Tensor:
    return quat_to_rotmat(params["quats"].detach()[idx])


def reset_opacity(
    params: dict[str, Tensor], optimizer: torch.optim.Optimizer | None, value: float = 0.01
) -> None:
    """Clamp opacities to at most `value` and zero their optimiser moments ([1]_, 5.2)."""
    ops = params["opacities"]
    with torch.no_grad():
        ops.clamp_(max=float(logit(value)))
    st = optimizer.state.get(ops) if optimizer is not None else None
    if st:
        for buf in st.values():
            if torch.is_tensor(buf) and buf.shape == ops.shape:
                buf.zero_()
