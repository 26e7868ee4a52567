"""The paper's losses: focal loss on the score logits, smooth L1 on the geometry over positives."""

import torch
import torch.nn.functional as F


def focal_loss(logits, target, valid, alpha=0.25, gamma=2.0):
    """Sum over valid cells of Lin et al.'s focal loss (alpha-balanced)."""
    ce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    p = torch.sigmoid(logits)
    p_t = p * target + (1 - p) * (1 - target)
    alpha_t = alpha * target + (1 - alpha) * (1 - target)
    return (alpha_t * (1 - p_t) ** gamma * ce * valid).sum()


def geometry_loss(reg, target, positive):
    """Sum over positive cells of smooth L1 (beta 1) over the six regression channels."""
    per_cell = F.smooth_l1_loss(reg, target, reduction="none", beta=1.0).sum(dim=1)
    return (per_cell * positive).sum()


def pixor_loss(cls_logits, reg, score, valid, reg_target, positive):
    """(total, score part, geometry part), each normalized by the batch's positive count."""
    n_pos = positive.sum().clamp(min=1.0)
    cls = focal_loss(cls_logits[:, 0], score, valid) / n_pos
    geo = geometry_loss(reg, reg_target, positive) / n_pos
    return cls + geo, cls, geo
