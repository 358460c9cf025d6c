"""svrbench.metrics: geometry and image metrics as pure functions over arrays. The learned image
metrics (``svrbench.metrics.lpips``, ``.clip``) import torch, so they are not re-exported here. Metric names,
directions and labels live in :mod:`svrbench.bench.eval.catalogue`."""

from svrbench.metrics.chamfer import (FScore, NNResult, accuracy, chamfer_l1, chamfer_l2, completeness, fscore,
                      hausdorff, nn_distances)
from svrbench.metrics.image import PSNR_CAP_DB, cap_psnr, composite, mask_iou, psnr, psnr_masked, ssim
from svrbench.metrics.nearest import NearestIndex
from svrbench.metrics.normals import normal_consistency
from svrbench.metrics.sampling import SurfaceSamples, face_areas, sample_surface
from svrbench.metrics.volume import VolumeIoU, is_watertight, volume_iou

__all__ = [
    "FScore", "NearestIndex", "NNResult", "SurfaceSamples", "VolumeIoU", "accuracy",
    "chamfer_l1", "chamfer_l2", "completeness", "face_areas", "fscore", "hausdorff",
    "is_watertight", "nn_distances", "normal_consistency", "sample_surface", "volume_iou",
    "PSNR_CAP_DB", "cap_psnr", "composite", "mask_iou", "psnr", "psnr_masked", "ssim",
]
