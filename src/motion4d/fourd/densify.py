"""Policy of adaptive density control: when to clone, split, prune and reset ([1]_, 5.2).

`DensifyStrategy` decides; the tensor and optimiser surgery is in
`motion4d.fourd.densify_ops`. The strategy works on any parameter dict with
``means``, ``scales``, ``quats`` and ``opacities`` along dimension 0 (the static
`motion4d.fourd.Gaussians.params`, or a dynamic model's canonical Gaussians), so every
model shares one schedule:

* every step before `stop`: accumulate the norm of the view-space positional gradient
  (in NDC units, as [1]_) and the largest screen radius of each visible Gaussian;
* every `every` steps in [`start`, `stop`): clone small / split large Gaussians whose
  mean gradient exceeds `grad_threshold`, then prune transparent ones and, once the
  first opacity reset has passed, the very large ones (world size above `prune_scale3d`
  times the larger of the scene extent and the Gaussian's nearest camera depth, or,
  seen from nearer than the extent, screen radius above `prune_scale2d` times the
  image side);
* every `reset_every` steps before `stop`: reset the opacities to 0.01.

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4), 2023.
.. [2] V. Ye et al., "gsplat: An Open-Source Library for Gaussian Splatting",
   arXiv:2409.06765, 2024 (the screen-size test as a fraction of the image side).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from motion4d.fourd import densify_ops
from motion4d.fourd.raster import RenderOutput

__all__ = ["DensifyStrategy", "step_renders"]


def step_renders(out: RenderOutput | Sequence[RenderOutput]) -> list[RenderOutput]:
    """The renders of one step as a list (a single `RenderOutput` or a sequence)."""
    return [out] if isinstance(out, RenderOutput) else list(out)


@dataclass(frozen=True)
class DensifyStrategy:
    """Adaptive density control of [1]_ (section 5.2), as explicit step hooks.

    Parameters
    ----------
    start, stop : int, default 100, 1500
        Iterations between which densification runs.
    every : int, default 100
        Densify and prune every `every` iterations.
    grad_threshold : float, default 0.0002
        Mean norm of the view-space positional gradient (NDC units, as in [1]_)
        above which a Gaussian is cloned (small) or split (large).
    percent_dense : float, default 0.01
        Gaussians with max scale above this fraction of the scene extent split.
    split_factor : float, default 1.6
        Scale divisor of the two children of a split.
    prune_opacity : float, default 0.005
        Gaussians more transparent than this are removed.
    reset_every : int or None, default None
        Opacities are clamped to 0.01 every `reset_every` iterations before `stop`;
        None gives ``stop // 5`` rounded to a multiple of `every`, at least three
        refinements apart ([1]_ resets every 3000 of its 15000 densification steps, 30
        refinements apart; a reset at every refinement of a short fit leaves the
        Gaussians no time to recover before the next prune). 0 disables the reset.
    prune_scale3d : float or None, default 0.1
        After the first reset, Gaussians with max scale above this fraction of the
        scene extent are pruned ([1]_); None disables it. A Gaussian seen only from
        farther than the extent (a distant background, the sky) is measured against
        its nearest camera depth instead: [1]_'s rule assumes a bounded scene and would
        delete the large far Gaussians that cover a distant background, whose angular
        size, the quantity that matters on screen, is small.
    prune_scale2d : float or None, default 0.15
        After the first reset, Gaussians whose screen radius exceeded this fraction
        of the image side in some view since the last refinement are pruned ([2]_);
        None disables it. Only Gaussians seen from nearer than the scene extent (the
        floaters this rule is for); a smooth distant background is covered by
        Gaussians large on screen, and the world-size rule bounds their angular size.
    max_gaussians : int, default 200000
        No densification beyond this count.
    """

    start: int = 100
    stop: int = 1500
    every: int = 100
    grad_threshold: float = 0.0002
    percent_dense: float = 0.01
    split_factor: float = 1.6
    prune_opacity: float = 0.005
    reset_every: int | None = None
    prune_scale3d: float | None = 0.1
    prune_scale2d: float | None = 0.15
    max_gaussians: int = 200_000

    def __post_init__(self) -> None:
        for name in ("start", "stop", "every"):
            v = getattr(self, name)
            if int(v) != v or v < (1 if name == "every" else 0):
                raise ValueError(f"{name} must be a non-negative integer; got {v!r}")
        if self.reset_every is not None and (
            int(self.reset_every) != self.reset_every or self.reset_every < 0
        ):
            raise ValueError(
                f"reset_every must be an integer >= 0 or None; got {self.reset_every!r}"
            )

    @property
    def reset_interval(self) -> int:
        """Steps between opacity resets (0: never)."""
        if self.reset_every is not None:
            return int(self.reset_every)
        return max(3 * self.every, (self.stop // 5) // self.every * self.every)

    # -- policy: when ----------------------------------------------------------------

    def refines_at(self, step: int) -> bool:
        """Whether step `step` clones / splits / prunes."""
        return self.start <= step < self.stop and step % self.every == 0 and step > 0

    def resets_at(self, step: int) -> bool:
        """Whether step `step` resets the opacities."""
        r = self.reset_interval
        return r > 0 and step > 0 and step % r == 0 and step < self.stop

    def prunes_large_at(self, step: int) -> bool:
        """Whether the large / screen-filling Gaussians are pruned at a refinement step."""
        r = self.reset_interval
        return r > 0 and step > r

    # -- policy: which ---------------------------------------------------------------

    def initialize_state(self, n: int) -> dict[str, Tensor]:
        """Fresh statistics for `n` Gaussians (gradient, views, radius, nearest depth)."""
        return {
            "grad": torch.zeros(n),
            "count": torch.zeros(n),
            "radius": torch.zeros(n),
            "depth": torch.zeros(n),
        }

    def select(
        self, params: dict[str, Tensor], state: dict[str, Tensor], extent: float, step: int
    ) -> tuple[Tensor, Tensor]:
        """Masks of the Gaussians to clone and to split."""
        n = params["means"].shape[0]
        avg = state["grad"] / state["count"].clamp_min(1)
        big = torch.exp(params["scales"].detach()).max(dim=1).values > self.percent_dense * extent
        want = avg >= self.grad_threshold
        if n >= self.max_gaussians:
            want[:] = False
        return want & ~big, want & big

    def prune_mask(
        self, params: dict[str, Tensor], state: dict[str, Tensor], extent: float, step: int
    ) -> Tensor:
        """Mask of the Gaussians to remove (transparent; large once resets began)."""
        drop = torch.sigmoid(params["opacities"].detach()) < self.prune_opacity
        if self.prunes_large_at(step):
            if self.prune_scale3d is not None:
                size = torch.exp(params["scales"].detach()).max(dim=1).values
                near = state.get("depth", torch.zeros_like(size))
                drop |= size > self.prune_scale3d * torch.clamp(near, min=extent)
            if self.prune_scale2d is not None and "radius" in state:
                big = state["radius"] > self.prune_scale2d
                if "depth" in state:  # a far background is left to the world-size rule
                    big &= state["depth"] <= extent
                drop |= big
        return drop

    # -- the hook --------------------------------------------------------------------

    @staticmethod
    def accumulate_gradients(
        state: dict[str, Tensor], out: RenderOutput, scale: float = 1.0
    ) -> None:
        """Add this step's screen-space mean gradient norm (in pixels) of the visible Gaussians.

        3DGS's densification statistic: the gradient of the projected means, scaled from
        normalised device coordinates to pixels, summed in ``state["grad"]`` and counted
        in ``state["count"]``. `scale` multiplies the gradient (the number of views of a
        step whose loss is their mean, so each view counts as if fitted alone).
        """
        m2 = out.projected.means2d
        h, w = out.alpha.shape
        g = m2.grad.detach() * torch.tensor([scale * w / 2.0, scale * h / 2.0], dtype=m2.dtype)
        vis = out.projected.visible
        state["grad"][vis] += torch.linalg.vector_norm(g[vis], dim=-1).float()
        state["count"][vis] += 1

    def step_post_backward(
        self,
        params: dict[str, Tensor],
        optimizer: torch.optim.Optimizer,
        state: dict[str, Tensor],
        out: RenderOutput | Sequence[RenderOutput],
        step: int,
        scene_extent: float,
    ) -> bool:
        """After ``optimizer.step()``: accumulate statistics and, on schedule, act.

        Parameters
        ----------
        params : dict of Tensor
            The Gaussians' leaves (``Gaussians.params``); updated in place.
        optimizer : torch.optim.Optimizer
        state : dict of Tensor
            From `initialize_state`; updated in place.
        out : RenderOutput or sequence of RenderOutput
            This step's render(s) (their ``projected.means2d`` must have retained their
            grad); several when the step's loss is the mean over several views.
        step : int
        scene_extent : float

        Returns
        -------
        bool
            True when this step pruned or grew the set: rows may have been removed,
            replaced or reordered even where the count is unchanged, so anything
            indexed by Gaussian (a model's attachment, neighbour lists) is stale.
        """
        renders = step_renders(out)
        for o in renders:
            if step >= self.stop or o.projected.means2d.grad is None:
                continue
            self.accumulate_gradients(state, o, len(renders))
            h, w = o.alpha.shape
            vis = o.projected.visible
            r = o.projected.extents.detach().max(dim=1).values.float() / max(h, w)
            state["radius"][vis] = torch.maximum(state["radius"][vis], r[vis])
            if "depth" in state:
                z = o.projected.depths.detach().float()[vis]
                seen = state["depth"][vis]
                state["depth"][vis] = torch.where(seen > 0, torch.minimum(seen, z), z)
        changed = self.refine(params, optimizer, state, scene_extent, step)
        if self.resets_at(step):
            densify_ops.reset_opacity(params, optimizer, 0.01)
        return changed

    def refine(
        self,
        params: dict[str, Tensor],
        optimizer: torch.optim.Optimizer,
        state: dict[str, Tensor],
        scene_extent: float,
        step: int,
        **grow_options: Any,
    ) -> bool:
        """On a refinement step: prune, then clone and split; the statistics restart.

        `grow_options` go to `densify_ops.grow` beside ``split_factor``. Returns True when
        the set changed (the value `step_post_backward` returns).
        """
        if not self.refines_at(step):
            return False
        clone, split = self.select(params, state, scene_extent, step)
        # children of a split inherit the parent's statistics: prune decisions first
        keep = ~self.prune_mask(params, state, scene_extent, step)
        clone &= keep
        split &= keep
        densify_ops.prune(params, optimizer, keep)
        idx = keep.nonzero()[:, 0]
        densify_ops.grow(
            params,
            optimizer,
            clone[idx],
            split[idx],
            split_factor=self.split_factor,
            **grow_options,
        )
        state.update(self.initialize_state(params["means"].shape[0]))
        return bool((~keep).any() or clone.any() or split.any())
