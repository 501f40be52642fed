"""Training pairs from a dataset folder, with the paper's 2D augmentations (supp. §3.1).

Each item is what the losses need (batch contract at the top of :mod:`linestyle_training.losses`)::

    maps_a      (6, h, w)  geometry maps M_a at frame a
    maps_b      (6, h, w)  M_b at a frame b != a of the same shot
    drawing_a   (1, h, w)  I_{a,x}: label x at frame a            (the target)
    drawing_b   (1, h, w)  I_{b,x}: the same label x at frame b   (the style reference)
    drawing_a2  (1, h, w)  I_{a,y}: a label y != x at frame a     (second style, interpolation)
    mask_a      (1, h, w)  coverage of frame a (float 0/1), mask_b likewise
    frame_a, frame_b, label_x, label_y   int64 indices (into the reader's frames and labels)

Augmentation (translation, rotation, scaling, flipping) is one affine map per frame, applied
identically to everything of that frame — maps and drawings resampled bilinearly, the mask by nearest
neighbour — with zero (background, paper) outside the image. Frame b gets its own random map: its
drawing only has to carry the style, not the placement. With ``crop`` (e.g. 128² crops of 256² data,
line width preserved) the crop is centred on a random covered pixel (probability ``crop_on_mask``) or
anywhere. Randomness comes from the ``rng`` given to :meth:`PairDataset.sample`, or from
``(seed, epoch, index)`` in ``__getitem__`` — so a resumed run sees the same items.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from linestyle.dataset import Dataset as DatasetReader
from linestyle.dataset import open as open_dataset
from linestyle.errors import DatasetError

log = logging.getLogger(__name__)

__all__ = ["Augment", "PairDataset", "DatasetSource", "affine_grid", "warp"]


@dataclass(frozen=True)
class Augment:
    """Random 2D augmentation ranges (supp. §3.1: translation, rotation, scaling, flipping)."""

    translate: float = 0.08  # max shift, fraction of the image size (without crops)
    rotate: float = 15.0  # max rotation, degrees
    scale: tuple[float, float] = (0.85, 1.15)  # zoom range (> 1 enlarges)
    hflip: float = 0.5  # probability of a left-right flip
    vflip: float = 0.0  # probability of an upside-down flip

    @classmethod
    def none(cls) -> Augment:
        return cls(translate=0.0, rotate=0.0, scale=(1.0, 1.0), hflip=0.0, vflip=0.0)

    @property
    def identity(self) -> bool:
        return self == Augment.none()


@dataclass(frozen=True)
class Transform:
    """Output pixel p ↦ input pixel ``centre + A @ (p - out_centre)`` (pixel units, x right, y down)."""

    matrix: np.ndarray  # (2, 2)
    centre: np.ndarray  # (2,) input pixel coordinates the output centre samples


def _draw_transform(
    rng: np.random.Generator,
    augment: Augment,
    in_size: tuple[int, int],
    out_size: tuple[int, int],
    base_scale: float,
    mask: np.ndarray | None,
    crop: bool,
    crop_on_mask: float,
) -> Transform:
    in_w, in_h = in_size
    angle = math.radians(rng.uniform(-augment.rotate, augment.rotate)) if augment.rotate else 0.0
    lo, hi = augment.scale
    zoom = math.exp(rng.uniform(math.log(lo), math.log(hi))) if hi > lo else lo
    fx = -1.0 if rng.random() < augment.hflip else 1.0
    fy = -1.0 if rng.random() < augment.vflip else 1.0
    c, s = math.cos(angle), math.sin(angle)
    # Inverse map: undo the flip, the rotation and the zoom (output → input).
    rot = np.array([[c, s], [-s, c]])
    matrix = rot @ np.diag([fx, fy]) / (zoom * base_scale)
    if crop:
        covered = None
        if mask is not None and rng.random() < crop_on_mask:
            covered = np.flatnonzero(mask.reshape(-1))
        if covered is not None and covered.size:
            k = int(covered[rng.integers(covered.size)])
            centre = np.array([k % in_w + 0.5, k // in_w + 0.5])
        else:
            centre = np.array([rng.uniform(0, in_w), rng.uniform(0, in_h)])
    else:
        shift = rng.uniform(-augment.translate, augment.translate, size=2) * np.array([in_w, in_h])
        centre = np.array([in_w / 2.0, in_h / 2.0]) + shift
    return Transform(matrix=matrix, centre=centre)


def _centred_transform(in_size, base_scale: float, mask: np.ndarray | None) -> Transform:
    """No augmentation: the output centred on the mask's centroid (or the image centre)."""
    in_w, in_h = in_size
    centre = np.array([in_w / 2.0, in_h / 2.0])
    if mask is not None and mask.any():
        rows, cols = np.nonzero(mask)
        centre = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
    return Transform(matrix=np.eye(2) / base_scale, centre=centre)


def affine_grid(
    transform: Transform, in_size: tuple[int, int], out_size: tuple[int, int]
) -> torch.Tensor:
    """The (1, h, w, 2) ``grid_sample`` grid (align_corners=False) of ``transform``."""
    in_w, in_h = in_size
    out_w, out_h = out_size
    v, u = torch.meshgrid(
        torch.arange(out_h, dtype=torch.float64) + 0.5,
        torch.arange(out_w, dtype=torch.float64) + 0.5,
        indexing="ij",
    )
    d = torch.stack([u - out_w / 2.0, v - out_h / 2.0], dim=-1)  # (h, w, 2)
    a = torch.as_tensor(transform.matrix, dtype=torch.float64)
    p = d @ a.T + torch.as_tensor(transform.centre, dtype=torch.float64)
    grid = torch.stack([p[..., 0] / in_w * 2.0 - 1.0, p[..., 1] / in_h * 2.0 - 1.0], dim=-1)
    return grid.to(torch.float32)[None]


def warp(
    linear: np.ndarray, mask: np.ndarray, grid: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Resample (C,H,W) ``linear`` channels bilinearly and the (H,W) ``mask`` by nearest neighbour."""
    x = torch.from_numpy(np.ascontiguousarray(linear, dtype=np.float32))[None]
    m = torch.from_numpy(np.ascontiguousarray(mask, dtype=np.float32))[None, None]
    out = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    out_mask = F.grid_sample(m, grid, mode="nearest", padding_mode="zeros", align_corners=False)
    return out[0], out_mask[0]


class PairDataset(torch.utils.data.Dataset):
    """Training pairs of a dataset (see the module docstring).

    Parameters
    ----------
    data : dataset folder(s) or an opened :class:`linestyle.dataset.Dataset`.
    resolution : H (= W unless the data is not square) the drawings are resampled to before
        cropping; default the data's own (no resampling).
    crop : output side of a random crop (0: the whole image).
    augment : :class:`Augment` ranges, or None for none (validation).
    labels : restrict x and y to these labels (default all 68).
    frames : restrict a and b to these frame indices (e.g. a train / validation split).
    seed : base of ``__getitem__``'s per-item randomness; :meth:`set_epoch` changes it per epoch.
    crop_on_mask : probability that a crop is centred on a covered pixel.
    """

    def __init__(
        self,
        data: str | os.PathLike | Sequence | DatasetReader,
        resolution: int | None = None,
        crop: int = 0,
        augment: Augment | None = Augment(),
        labels: Sequence[str] | None = None,
        frames: Sequence[int] | None = None,
        seed: int = 0,
        crop_on_mask: float = 0.9,
        composed: float = 0.0,
        family_balance: bool = False,
        family_weight_max: float = 8.0,
    ):
        self.data = data if isinstance(data, DatasetReader) else open_dataset(data)
        self.has_layers = bool(self.data.manifest["config"].get("keep_layers"))
        if (composed > 0 or family_balance) and not self.has_layers:
            raise DatasetError(
                f"{self.data.folders[0]}: composed styles and per-family balance need the NPR "
                "layers; remake the dataset with linestyle-train dataset --keep-layers"
            )
        self.composed = float(composed)
        self.family_balance = bool(family_balance)
        self.family_weight_max = float(family_weight_max)
        if len(self.data) == 0:
            raise DatasetError(f"{self.data.folders[0]}: the dataset holds no frame yet")
        self.labels = list(labels) if labels is not None else list(self.data.labels)
        for label in self.labels:
            self.data.label_index(label)
        if len(self.labels) < 2:
            raise DatasetError("pair sampling needs at least two labels (x and y != x)")
        self.frame_ids = list(range(len(self.data))) if frames is None else [int(i) for i in frames]
        width, height = self.data.size
        self.in_size = (width, height)
        self.base_scale = 1.0 if not resolution else float(resolution) / height
        if crop:
            self.out_size = (int(crop), int(crop))
        else:
            self.out_size = (round(width * self.base_scale), round(height * self.base_scale))
        self.crop = bool(crop)
        self.augment = augment
        self.seed = int(seed)
        self.epoch = 0
        self.crop_on_mask = float(crop_on_mask)
        # Frames of the same shot, for choosing b.
        shot_of = [self.data.frames[i][0] for i in self.frame_ids]
        by_shot: dict[str, list[int]] = {}
        for i, shot in zip(self.frame_ids, shot_of):
            by_shot.setdefault(shot, []).append(i)
        self._same_shot = {i: by_shot[s] for i, s in zip(self.frame_ids, shot_of)}
        lonely = sorted(s for s, ids in by_shot.items() if len(ids) < 2)
        if lonely:
            log.warning(
                "shot(s) %s have a single frame: their frame b is frame a itself", ", ".join(lonely)
            )

    def __len__(self) -> int:
        return len(self.frame_ids) * len(self.labels)

    def set_epoch(self, epoch: int) -> None:
        """Change ``__getitem__``'s randomness (call once per epoch, like DistributedSampler)."""
        self.epoch = int(epoch)

    def __getitem__(self, index: int) -> dict:
        if not 0 <= index < len(self):
            raise IndexError(index)
        rng = np.random.default_rng([self.seed, self.epoch, int(index)])
        a_pos, x_pos = divmod(int(index), len(self.labels))
        return self.item(self.frame_ids[a_pos], self.labels[x_pos], rng)

    def sample(self, rng: np.random.Generator, augment: bool = True) -> dict:
        """One random item (frame a, label x uniformly) drawn with ``rng``."""
        a = self.frame_ids[int(rng.integers(len(self.frame_ids)))]
        x = self.labels[int(rng.integers(len(self.labels)))]
        return self.item(a, x, rng, augment=augment)

    def item(self, a: int, x: str, rng: np.random.Generator, augment: bool = True) -> dict:
        """The item for frame index ``a`` and label ``x`` (b and y drawn with ``rng``)."""
        others = [i for i in self._same_shot[a] if i != a]
        b = others[int(rng.integers(len(others)))] if others else a
        ys = [label for label in self.labels if label != x]
        y = ys[int(rng.integers(len(ys)))]
        specs = None
        if self.composed > 0 and rng.random() < self.composed:
            specs = sample_composed(rng)
        spec_x, spec_y = specs if specs is not None else (npr_label_spec(x), npr_label_spec(y))
        if specs is None and not self.family_balance:
            got_a = self.data.read(a, [x, y])
            got_b = self.data.read(b, [x])
            index_x, index_y = self.data.label_index(x), self.data.label_index(y)
        else:
            got_a, got_b, index_x, index_y, x, y = self._read_layers(a, b, x, y, specs)
        aug = self.augment if augment else None
        out: dict = {}
        extra_a = [n for n in ("weight/x", "weight/y") if n in got_a]
        for key, got, drawings in (("a", got_a, [x, y] + extra_a), ("b", got_b, [x])):
            if aug is None:
                transform = _centred_transform(
                    self.in_size, self.base_scale, got["mask"] if self.crop else None
                )
            else:
                transform = _draw_transform(
                    rng,
                    aug,
                    self.in_size,
                    self.out_size,
                    self.base_scale,
                    got["mask"],
                    self.crop,
                    self.crop_on_mask,
                )
            grid = affine_grid(transform, self.in_size, self.out_size)
            linear = np.concatenate([got["maps"], np.stack([got[d] for d in drawings])])
            warped, mask = warp(linear, got["mask"], grid)
            out[f"maps_{key}"] = warped[:6]
            out[f"mask_{key}"] = mask
            if key == "a":
                out["drawing_a"] = warped[6:7].clamp_(0.0, 1.0)
                out["drawing_a2"] = warped[7:8].clamp_(0.0, 1.0)
                if extra_a:
                    out["ink_weight_a"] = warped[8:9]
                    out["ink_weight_a2"] = warped[9:10]
            else:
                out["drawing_b"] = warped[6:7].clamp_(0.0, 1.0)
        out["frame_a"] = torch.tensor(a, dtype=torch.int64)
        out["frame_b"] = torch.tensor(b, dtype=torch.int64)
        out["label_x"] = torch.tensor(index_x, dtype=torch.int64)
        out["label_y"] = torch.tensor(index_y, dtype=torch.int64)
        out["family_x"] = torch.tensor(family_levels(spec_x), dtype=torch.int64)
        out["family_y"] = torch.tensor(family_levels(spec_y), dtype=torch.int64)
        return out

    def _read_layers(self, a: int, b: int, x: str, y: str, specs):
        """Frames a and b with drawings composed from their NPR layers: the composed styles
        ``specs = (x, y)``, or the labels x and y (NPR labels re-composed, so their family
        weights are known; other labels read as stored, weight 1)."""
        la, lb = self.data.layers(a), self.data.layers(b)
        spec_x, spec_y = specs if specs is not None else (npr_label_spec(x), npr_label_spec(y))
        stored = [lab for lab, sp in ((x, spec_x), (y, spec_y)) if sp is None]
        got_a = self.data.read(a, sorted(set(stored)))
        got_b = self.data.read(b, [x] if spec_x is None else [])
        names = []
        for lab, sp, tag in ((x, spec_x, "x"), (y, spec_y, "y")):
            name = lab if sp is None else style_name(sp)
            if sp is not None:
                got_a[name] = compose_style(la, sp)
                weight = family_weights(la, sp, self.family_weight_max)
            else:
                weight = np.ones_like(got_a[name])
            got_a[f"weight/{tag}"] = weight if self.family_balance else np.ones_like(weight)
            names.append(name)
        if spec_x is not None:
            got_b[names[0]] = compose_style(lb, spec_x)
        index = [
            self.data.label_index(lab) if sp is None else style_index(sp)
            for lab, sp in ((x, spec_x), (y, spec_y))
        ]
        return got_a, got_b, index[0], index[1], names[0], names[1]


#: line families a composed style adds to the contours, in NPR layer-name order
COMPOSED_FAMILIES = ("sc", "rv", "ar")
#: the five line-selection styles of issue 22 as (sc, rv, ar) levels (None: family off)
CANONICAL_STYLES = (
    (None, None, None),  # contours only
    (0, None, None),  # + suggestive contours
    (None, 0, None),  # + ridges / valleys
    (None, None, 0),  # + apparent ridges
    (0, 0, 0),  # all families, level 0
)


def family_levels(spec: tuple | None) -> list[int]:
    """Targets of the family head: each family's level 0-3, 4 when it is off, -1 for a drawing
    that is not an NPR composition (Canny, or no spec)."""
    if spec is None:
        return [-1] * len(COMPOSED_FAMILIES)
    return [4 if lev is None else int(lev) for lev in spec]


def style_name(spec: tuple) -> str:
    """``(0, None, 2)`` -> ``"c+sc0+ar2"`` (contours are always drawn)."""
    parts = ["c"] + [f"{f}{lev}" for f, lev in zip(COMPOSED_FAMILIES, spec) if lev is not None]
    return "+".join(parts)


def style_index(spec: tuple) -> int:
    """A label index for a composed style, past every dataset label (1000 + base-5 code)."""
    code = 0
    for lev in spec:
        code = code * 5 + (4 if lev is None else int(lev))
    return 1000 + code


def npr_label_spec(label: str) -> tuple | None:
    """The (sc, rv, ar) levels of an NPR training label ``"sc1-rv0-ar3"``; None for others."""
    parts = label.split("-")
    if len(parts) != 3 or [p[:2] for p in parts] != list(COMPOSED_FAMILIES):
        return None
    try:
        return tuple(int(p[2:]) for p in parts)
    except ValueError:
        return None


def compose_style(layers: dict, spec: tuple) -> np.ndarray:
    """The drawing of a composed style: the max of the contours and the chosen family layers."""
    out = layers["contours"].copy()
    for family, lev in zip(COMPOSED_FAMILIES, spec):
        if lev is not None:
            np.maximum(out, layers[f"{family}{lev}"], out=out)
    return out


def family_weights(layers: dict, spec: tuple, weight_max: float = 8.0) -> np.ndarray:
    """(H, W) weights of the ink pixels of a composed drawing so that every line family present
    counts equally (issue 22 (c)): a family's pixels get ``N_ink / (F · N_family)``, clipped to
    ``[1 / weight_max, weight_max]``; paper pixels 1. A pixel belongs to the layer with most ink
    there (the contours win ties)."""
    names = ["contours"] + [
        f"{f}{lev}" for f, lev in zip(COMPOSED_FAMILIES, spec) if lev is not None
    ]
    stack = np.stack([layers[n] for n in names])
    ink = stack.max(0) > 0.5
    owner = stack.argmax(0)
    weights = np.ones(ink.shape, np.float32)
    if not ink.any():
        return weights
    counts = np.bincount(owner[ink], minlength=len(names)).astype(np.float64)
    present = counts > 0
    per = ink.sum() / (present.sum() * np.maximum(counts, 1.0))
    per = np.clip(per, 1.0 / weight_max, weight_max).astype(np.float32)
    weights[ink] = per[owner[ink]]
    return weights


def sample_composed(rng: np.random.Generator) -> tuple[tuple, tuple]:
    """A composed style x (half the time one of :data:`CANONICAL_STYLES`, else any combination)
    and a hard negative y: x with one family switched on (at level 0 or 1) or off, or moved by
    two or more levels."""
    if rng.random() < 0.5:
        x = CANONICAL_STYLES[int(rng.integers(len(CANONICAL_STYLES)))]
    else:
        x = tuple(None if v == 4 else int(v) for v in rng.integers(0, 5, size=3))
    y = list(x)
    f = int(rng.integers(3))
    if y[f] is None:
        y[f] = int(rng.integers(2))
    elif rng.random() < 0.7:
        y[f] = None
    else:
        y[f] = (y[f] + 2) % 4
    return tuple(x), tuple(y)


def collate(items: Sequence[dict], device=None) -> dict:
    """Stack items into a batch dict (optionally moved to ``device``)."""
    batch = {key: torch.stack([item[key] for item in items]) for key in items[0]}
    if device is not None:
        batch = {key: value.to(device) for key, value in batch.items()}
    return batch


class DatasetSource:
    """The training loop's data source over dataset folders (``fit.open_source``).

    ``batch(batch_size, rng, device)`` draws augmented pairs with the loop's per-step ``rng`` (exact
    resume); ``validation_batch`` is fixed and unaugmented (centred crops). Output side:
    ``config.crop_size`` if set, else ``config.resolution``.
    """

    def __init__(
        self,
        folders: Sequence[str | os.PathLike],
        config,
        seed: int = 0,
        augment: Augment | None = Augment(),
    ):
        self.folders = [str(f) for f in folders]
        reader = open_dataset(self.folders)
        resolution = int(getattr(config, "resolution", 0) or reader.size[1])
        if resolution != reader.size[1]:
            log.warning(
                "dataset is %dx%d, config resolution %d: drawings are resampled (line width "
                "changes); make the dataset at --size %d instead",
                *reader.size,
                resolution,
                resolution,
            )
        crop = int(getattr(config, "crop_size", 0) or 0)
        if not crop and reader.size[0] != reader.size[1]:
            crop = resolution  # the networks want square inputs
        self.pairs = PairDataset(
            reader,
            resolution=resolution,
            crop=crop,
            augment=augment,
            seed=seed,
            composed=float(getattr(config, "composed_labels", 0.0) or 0.0),
            family_balance=bool(getattr(config, "family_balance", False)),
            family_weight_max=float(getattr(config, "family_weight_max", 8.0)),
        )
        self.reader = reader

    def batch(self, batch_size: int, rng: np.random.Generator, device) -> dict:
        return collate([self.pairs.sample(rng) for _ in range(batch_size)], device)

    def validation_batch(self, batch_size: int, device) -> dict:
        rng = np.random.default_rng(12345)
        return collate([self.pairs.sample(rng, augment=False) for _ in range(batch_size)], device)

    def provenance(self) -> dict:
        m = self.reader.manifest
        return {
            "data": self.folders,
            "frames": len(self.reader),
            "labels": len(self.reader.labels),
            "size": list(self.reader.size),
            "shots": {name: info.get("stage") for name, info in m.get("shots", {}).items()},
            "dataset_code_version": m.get("code_version"),
            "normalisation": {
                name: info.get("normalisation") for name, info in m.get("shots", {}).items()
            },
        }
