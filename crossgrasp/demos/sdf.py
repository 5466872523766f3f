"""A sampled signed distance field of one object: a regular grid, trilinear and differentiable in torch.

Grasp synthesis needs the signed distance (and its gradient, the outward normal) at tens of thousands of hand points
per optimisation step. The exact mesh query (`crossgrasp.objects.MeshQuery`, open3d ray casting) is exact but neither
batched in torch nor differentiable, so it is sampled once per object onto a grid and read back by trilinear
interpolation (`torch.nn.functional.grid_sample`). Outside the grid the field continues as the border value plus the
distance to the grid box, so points far from the object still feel a pull toward it. Pure torch/numpy.

Example:
    >>> import torch
    >>> from crossgrasp.objects.procedural import box_mesh
    >>> from crossgrasp.objects.query import MeshQuery
    >>> sdf = ObjectSDF.from_query(MeshQuery(box_mesh((0.1, 0.1, 0.1))), (-0.05,) * 3, (0.05,) * 3, cell=0.004)
    >>> round(float(sdf(torch.tensor([[0.08, 0.0, 0.0]]))[0]), 3)
    0.03
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

__all__ = ["ObjectSDF"]


class ObjectSDF:
    """Signed distance (m, negative inside) on a grid over an axis-aligned box of the object's frame.

    Args:
        values: (nx, ny, nz) signed distances at the grid nodes.
        lower: (3,) the position of node (0, 0, 0); cell: the node spacing (m).
        dtype: the dtype of the tensors it returns.
    """

    def __init__(self, values: np.ndarray, lower: np.ndarray, cell: float, dtype: torch.dtype = torch.float32) -> None:
        values = np.asarray(values, dtype=np.float64)
        if values.ndim != 3 or min(values.shape) < 2:
            raise ValueError(f"values must be a 3-D grid with at least 2 nodes per axis, got shape {values.shape}")
        if not np.all(np.isfinite(values)):
            raise ValueError("the signed distance grid has non-finite values; the object mesh is broken")
        if not cell > 0:
            raise ValueError(f"cell must be positive, got {cell}")
        self.cell = float(cell)
        self.lower = torch.as_tensor(np.asarray(lower, dtype=np.float64), dtype=dtype)
        self.shape = values.shape
        self.upper = self.lower + self.cell * (torch.tensor(self.shape, dtype=dtype) - 1)
        # grid_sample wants (N, C, D, H, W) with x indexing W: store as [z, y, x]
        self.grid = torch.as_tensor(values.transpose(2, 1, 0).copy(), dtype=dtype)[None, None]

    @classmethod
    def from_query(cls, query, lower, upper, *, cell: float = 0.004, margin: float = 0.04, dtype=torch.float32):
        """Sample `query.signed_distance` (a `MeshQuery`) over [lower - margin, upper + margin] at spacing `cell`."""
        lo = np.asarray(lower, dtype=np.float64) - margin
        hi = np.asarray(upper, dtype=np.float64) + margin
        n = np.maximum(np.ceil((hi - lo) / cell).astype(int) + 1, 2)
        axes = [lo[i] + cell * np.arange(n[i]) for i in range(3)]
        xx, yy, zz = np.meshgrid(*axes, indexing="ij")
        pts = np.stack([xx.ravel(), yy.ravel(), zz.ravel()], axis=1)
        values = query.signed_distance(pts).reshape(n)
        return cls(values, lo, cell, dtype=dtype)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) points in the object frame -> (...) signed distances, differentiable in the points."""
        shape = points.shape[:-1]
        p = points.reshape(-1, 3)
        lower, upper = self.lower.to(p), self.upper.to(p)
        inside_box = torch.minimum(torch.maximum(p, lower), upper)
        outside = (p - inside_box).norm(dim=-1)
        # normalised coordinates in [-1, 1] (align_corners=True: -1 and 1 are the first and last nodes)
        u = 2.0 * (inside_box - lower) / (upper - lower) - 1.0
        v = F.grid_sample(self.grid.to(p), u.view(1, 1, 1, -1, 3), mode="bilinear", align_corners=True)
        return (v.view(-1) + outside).view(shape)

    def normals(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) unit outward normals: the normalised gradient of the field (central differences, half a cell)."""
        h = 0.5 * self.cell
        eye = torch.eye(3, dtype=points.dtype, device=points.device) * h
        g = torch.stack([self(points + eye[i]) - self(points - eye[i]) for i in range(3)], dim=-1)
        return g / g.norm(dim=-1, keepdim=True).clamp_min(1e-12)
