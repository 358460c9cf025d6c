"""The silhouette loss on the SDF lattice (``methods/metta/silhouette.py``): its carve, growth and fill parts,
and how far the views' visual hull reaches (what frames MeTTA's lattice)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from svrbench.methods.metta.dmtet import GridTensors, marching_tets
from svrbench.methods.metta.render import project, rasterize
from svrbench.methods.metta.silhouette import hull_reach, lattice_silhouette_loss
from svrbench.methods.metta.tets import tet_grid
from svrbench.methods.metta.vcam import VirtualCamera

RES, SIZE = 24, 72  # the lattice (cubes a side) and the masks' pixels


def _setup():
    grid = GridTensors(tet_grid(RES, 2.1))
    cams = [VirtualCamera(e, a, 3.0)() for e, a in ((0, 0), (0, 90), (30, 45), (-20, 200), (60, 300))]
    return grid, cams


def _masks(grid, cams, sdf):
    v, f = marching_tets(grid.vertices, sdf, grid)
    return torch.stack([(rasterize(v, f, c, SIZE).mask > 0.5).float() for c in cams]).detach()


def _sphere(grid, r, centre=(0.0, 0.0, 0.0)):
    return (grid.vertices - torch.tensor(centre)).norm(dim=1) - r


def _fit(sdf0, grid, cams, masks, steps=150, fill=0.0):
    s = sdf0.clone().requires_grad_(True)
    opt = torch.optim.Adam([s], lr=0.02)
    for _ in range(steps):
        opt.zero_grad()
        lattice_silhouette_loss(s, grid.vertices, cams, masks, RES, 0.01, fill=fill).backward()
        opt.step()
    return s.detach()


def _coverage(grid, cams, masks):
    """Per view, derived here independently of silhouette.py: each lattice point's coarse pixel index, whether
    the view sees it, and that pixel's mask coverage."""
    coarse = torch.nn.functional.interpolate(masks[:, None], size=(RES, RES), mode="area")[:, 0]
    out = []
    for cam, m in zip(cams, coarse):
        uv, z = project(grid.vertices, cam, RES)
        ij = torch.floor(uv).long()
        ok = (z > 0) & (ij >= 0).all(1) & (ij < RES).all(1)
        pix = ij[:, 1] * RES + ij[:, 0]
        out.append((pix, ok, m.reshape(-1)[pix.clamp(0, RES * RES - 1)]))
    return out


def test_the_true_shape_scores_far_below_a_larger_or_smaller_one():
    grid, cams = _setup()
    masks = _masks(grid, cams, _sphere(grid, 0.5))
    loss = {r: float(lattice_silhouette_loss(_sphere(grid, r), grid.vertices, cams, masks, RES, 0.01))
            for r in (0.35, 0.5, 0.65)}
    assert loss[0.5] < 0.1 * loss[0.35] and loss[0.5] < 0.1 * loss[0.65], loss


def test_minimising_it_carves_to_the_silhouettes_and_grows_into_them():
    grid, cams = _setup()
    masks = _masks(grid, cams, _sphere(grid, 0.5, (0.1, 0.0, 0.0)))
    d_true = (grid.vertices - torch.tensor([0.1, 0.0, 0.0])).norm(dim=1)
    # carve: a ball far too large loses everything the views see outside the sphere (beyond a lattice spacing)
    carved = _fit(_sphere(grid, 0.9), grid, cams, masks)
    far = d_true > 0.5 + 2 * grid.grid.spacing
    assert float((carved[far] < 0).float().mean()) < 0.02
    # growth: a small ball off-centre grows into the masks (free lattice values grow single points, whose tets
    # cover part of each pixel; the net's smoothness and the rasterised mask loss do the rest in MeTTA)
    small = _sphere(grid, 0.15, (-0.2, 0.1, 0.0))
    for sdf, lo, hi in ((small, 0.0, 0.2), (_fit(small, grid, cams, masks, steps=300), 0.7, 1.0)):
        got = _masks(grid, cams, sdf)
        assert lo <= float((got * masks).sum() / masks.sum()) <= hi  # share of the masks covered
        assert float((got * (1 - masks)).sum() / masks.sum()) < 0.03  # nothing grows outside them


def test_pixels_the_mask_covers_in_part_and_points_outside_the_image_are_free():
    grid, _ = _setup()
    sdf = _sphere(grid, 0.5).requires_grad_(True)
    cam = VirtualCamera(0.0, 0.0, 3.0, fov_deg=15.0)()  # sees only the middle of the lattice
    lattice_silhouette_loss(sdf, grid.vertices, [cam], torch.full((1, SIZE, SIZE), 0.5), RES, 0.01).backward()
    assert float(sdf.grad.abs().max()) == 0.0  # every pixel covered in part: no constraint either way
    sdf.grad = None
    lattice_silhouette_loss(sdf, grid.vertices, [cam], torch.zeros(1, SIZE, SIZE), RES, 0.01).backward()
    uv, z = project(grid.vertices, cam, RES)
    seen = ((uv >= 0) & (uv < RES)).all(1) & (z > 0)
    g, inside = sdf.grad, sdf.detach() < 0.01
    assert bool((g[~seen] == 0).all())  # outside the image: free
    assert bool((g[seen & inside] < 0).all()) and bool((g[seen & ~inside] == 0).all())  # seen: carved to the margin


def test_growth_pushes_in_only_points_that_no_view_carves():
    grid, cams = _setup()
    masks = _masks(grid, cams, _sphere(grid, 0.5, (0.1, 0.0, 0.0)))
    empty = _sphere(grid, 0.15, (-0.2, 0.1, 0.0)) + 0.3  # nothing inside: every inside pixel's ray grows a point
    carved, nearest = torch.zeros(len(empty), dtype=torch.bool), torch.zeros(len(empty), dtype=torch.bool)
    for pix_all, ok, c in _coverage(grid, cams, masks):
        carved |= ok & (c <= 1e-6)
        pix = pix_all[ok & (c >= 1 - 1e-6)]
        for p in torch.unique(pix):  # each inside pixel's ray: its point nearest to inside, over all its points
            on = torch.nonzero(ok & (c >= 1 - 1e-6))[:, 0][pix == p]
            nearest[on[empty[on].argmin()]] = True
    assert bool((nearest & carved).any())  # so growth over the whole ray would push carved points in
    s = empty.clone().requires_grad_(True)
    lattice_silhouette_loss(s, grid.vertices, cams, masks, RES, 0.01).backward()
    pushed_in = s.grad > 0  # growth's gradient; the carve's is negative
    assert bool(pushed_in.any()) and not bool((pushed_in & carved).any())


def test_fill_pushes_in_exactly_the_points_every_view_has_inside():
    grid, cams = _setup()
    masks = _masks(grid, cams, _sphere(grid, 0.5, (0.1, 0.0, 0.0)))
    empty = _sphere(grid, 0.15) + 0.3  # nothing inside: the carve has no gradient here, growth and fill do
    hull = torch.ones(len(empty), dtype=torch.bool)
    for _, ok, c in _coverage(grid, cams, masks):  # the views' hull: in every view's image, on its mask
        hull &= ok & (c >= 1 - 1e-6)
    grads = []
    for fill in (0.0, 1.0):
        s = empty.clone().requires_grad_(True)
        lattice_silhouette_loss(s, grid.vertices, cams, masks, RES, 0.01, fill=fill).backward()
        grads.append(s.grad.clone())
    extra = grads[1] - grads[0]  # the fill part's gradient alone
    assert bool(hull.any()) and torch.allclose(extra[hull], torch.full((int(hull.sum()),), 1.0 / int(hull.sum())))
    assert bool((extra[~hull] == 0).all())
    # minimised with fill, the empty lattice becomes the views' hull of wholly-inside coarse pixels (so up to a
    # coarse pixel inside each silhouette), nothing outside the masks
    filled = _fit(empty, grid, cams, masks, fill=1.0)
    assert bool((filled[hull] < 0).all())
    got = _masks(grid, cams, filled)
    assert float((got * masks).sum() / masks.sum()) > 0.7 and float((got * (1 - masks)).sum() / masks.sum()) < 0.03


def test_points_outside_a_views_image_are_neither_grown_nor_filled():
    """The views frame the whole object, so a lattice point outside one view's image is outside the object, even
    where every view that does see it has it on the mask (a ray through the object). Filled or grown, such points
    made a slab at the lattice's edge once MeTTA's frame was scaled to fit the hull (stool_00, session 23)."""
    grid = GridTensors(tet_grid(RES, 2.1))
    cams = [VirtualCamera(e, a, 1.6, fov_deg=40.0)() for e, a in ((0, 0), (0, 90), (30, 45), (-20, 200), (60, 300))]
    masks = _masks(grid, cams, _sphere(grid, 0.25))
    assert float(masks[:, 0].sum() + masks[:, -1].sum() + masks[:, :, 0].sum() + masks[:, :, -1].sum()) == 0.0
    seen_all = torch.ones(len(grid.vertices), dtype=torch.bool)
    seen_any, inside_where_seen = torch.zeros_like(seen_all), torch.ones_like(seen_all)
    for _, ok, c in _coverage(grid, cams, masks):
        seen_all &= ok
        seen_any |= ok
        inside_where_seen &= ~ok | (c >= 1 - 1e-6)
    assert bool((seen_any & ~seen_all & inside_where_seen).any())  # the points a "seeing views" hull would fill
    empty = _sphere(grid, 0.1) + 0.3
    for fill in (0.0, 1.0):  # growth alone, then with the fill
        s = empty.clone().requires_grad_(True)
        lattice_silhouette_loss(s, grid.vertices, cams, masks, RES, 0.01, fill=fill).backward()
        assert bool((s.grad[~seen_all] <= 0).all())  # pushed in (gradient > 0) only where every view sees
    filled = _fit(empty, grid, cams, masks, fill=1.0)
    far = grid.vertices.norm(dim=1) > 0.25 + 2 * grid.grid.spacing
    assert float((filled[far] < 0).float().sum()) == 0.0  # nothing inside far from the sphere


def test_hull_reach_contains_the_object_and_scales_with_the_frame():
    grid, _ = _setup()
    centre, r = torch.tensor([0.45, 0.0, -0.1]), 0.4
    views = [(e, a) for e in (-30, 0, 30, 60) for a in range(0, 360, 45)]
    reach = {}
    for k in (1.0, 1.5):  # the same scene in a frame scaled by k (object, cameras and radius together)
        cams = [VirtualCamera(e, a, 3.0 * k)() for e, a in views]
        g = GridTensors(tet_grid(RES, 2.1 * k))
        sdf = (g.vertices - k * centre).norm(dim=1) - k * r
        masks = _masks(g, cams, sdf)
        reach[k] = hull_reach(cams, masks, half=2.1 * k, n=96)
        if k == 1.0:  # the rendered mesh's own reach (about 0.83 along x; the sphere's 0.85)
            truth = float(marching_tets(g.vertices, sdf, g)[0].abs().max())
            masks_1 = masks
    cell = 2 * 2.1 / 96
    assert truth - cell <= reach[1.0] <= truth + 0.1  # 32 views: the hull hugs the sphere
    assert abs(reach[1.5] - 1.5 * reach[1.0]) <= 1.5 * cell
    # a box too small for the hull grows until it holds it (the answer is not the box's edge)
    cams = [VirtualCamera(e, a, 3.0)() for e, a in views]
    assert abs(hull_reach(cams, masks_1, half=0.3, n=24) - reach[1.0]) <= 2 * 0.3 * 8 / 24
    cams = [VirtualCamera(e, a, 3.0)() for e, a in views[:2]]
    assert hull_reach(cams, torch.zeros(2, SIZE, SIZE), half=2.1) == 0.0
    with pytest.raises(ValueError, match="2 cameras for 1 masks"):
        hull_reach(cams, torch.zeros(1, SIZE, SIZE), half=2.1)
