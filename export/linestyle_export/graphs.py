"""The five ONNX graphs of a model bundle, traced from torch.

Forward graphs (dynamic batch axis):

* ``geonet.onnx``     maps (B, 6, H, W)                  -> g (B, C, H/16, W/16)
* ``stylenet.onnx``   drawing (B, 1, H, W), maps          -> z (B, z_dim)
* ``generator.onnx``  g, z [, maps]                       -> drawing (B, 1, H, W), ink = 1

Embedding graphs (batch 1; the keyframe embedding of supplementary §2):

* ``embed_loss.onnx`` g, z, target [, maps]               -> loss
* ``embed_grad.onnx`` g, z, target [, maps]               -> loss, dloss/dz

with ``loss = sum_k mean | GauSm_k(target) - GauSm_k(G(g; z)) |`` over the blur pyramid (supp. eq. 1
 with the L1 norm as a mean over pixels;
kernel sizes scaled with resolution by :func:`linestyle.gaussian.blur_pyramid_kernel_sizes`, the
same Gaussian rule as training). ``maps`` is an input of the generator graphs only when the
generator re-injects the geometry maps (``config.geometry_skips != "none"``).

How the gradient is exported
----------------------------
``torch.onnx.export(dynamo=True)`` of ``make_fx(grad_and_value(loss))`` fails on this stack (torch
2.13, onnxscript 0.7): ``aten.convolution_backward`` and ``upsample_bilinear2d_backward`` have no ONNX
translation. So the graph is traced twice with :func:`torch.fx.experimental.proxy_tensor.make_fx`:

1. the forward loss with :data:`FORWARD_DECOMPOSITIONS`, which rewrite ×2 bilinear upsampling and
   reflect/replicate padding into slices, scalings and concatenations (whose backward is plain);
2. ``torch.func.grad_and_value`` of that graph with :data:`BACKWARD_DECOMPOSITIONS`:
   ``convolution_backward`` becomes a convolution with the flipped, transposed weight (stride 1) or a
   transposed convolution (stride > 1) — plus the weight gradient where one is requested — and
   ``slice_backward`` becomes a zero pad. ``upsample_bilinear2d_backward`` (only reached if an
   upsampling escapes pass 1) becomes its adjoint in slices; keeping ``Resize`` in the forward and
   using that adjoint measured no faster on the lite gradient graph, so pass 1 rewrites it.

The result is exported with dynamo at opset 18. ``z`` stays a graph *input*: as an initialiser it is
constant-folded and the gradient silently breaks.
"""

from __future__ import annotations

import inspect
import logging
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

aten = torch.ops.aten
log = logging.getLogger(__name__)

OPSET = 18

__all__ = [
    "OPSET",
    "FORWARD_DECOMPOSITIONS",
    "BACKWARD_DECOMPOSITIONS",
    "GeoNetGraph",
    "StyleNetGraph",
    "GeneratorGraph",
    "EmbedLoss",
    "trace_embed_loss",
    "trace_embed_grad",
    "export_onnx",
    "ExportError",
    "GraphSpec",
    "graph_specs",
    "generator_graph",
    "embed_loss_module",
    "example_inputs",
    "generator_inputs",
    "embed_inputs",
]


class ExportError(RuntimeError):
    """A network uses an operation the gradient export cannot rewrite."""


# ---------------------------------------------------------------------------------------------
# pass 1: forward rewrites (their backward is made of slices, pads, muls and cats)
# ---------------------------------------------------------------------------------------------
def _take(x: Tensor, dim: int, start: int, stop: int) -> Tensor:
    return aten.slice.Tensor(x, dim, start, stop, 1)


def _upsample2x_axis(x: Tensor, dim: int) -> Tensor:
    """×2 linear upsampling along ``dim`` with half-pixel centres (align_corners=False).

    out[2i] = 0.75 x[i] + 0.25 x[i-1],  out[2i+1] = 0.75 x[i] + 0.25 x[i+1], edges replicated.
    """
    n = x.shape[dim]
    if n == 1:
        return torch.cat([x, x], dim)
    prev = torch.cat([_take(x, dim, 0, 1), _take(x, dim, 0, n - 1)], dim)
    nxt = torch.cat([_take(x, dim, 1, n), _take(x, dim, n - 1, n)], dim)
    even = 0.75 * x + 0.25 * prev
    odd = 0.75 * x + 0.25 * nxt
    out = torch.stack([even, odd], dim + 1)
    shape = list(x.shape)
    shape[dim] = 2 * n
    return out.reshape(shape)


def _upsample_bilinear2d(x, output_size, align_corners, scales_h=None, scales_w=None):
    h, w = x.shape[-2], x.shape[-1]
    if align_corners or list(output_size) != [2 * h, 2 * w]:
        raise ExportError(
            f"gradient export supports ×2 bilinear upsampling with align_corners=False only, "
            f"got {h}x{w} -> {list(output_size)} align_corners={align_corners}"
        )
    return _upsample2x_axis(_upsample2x_axis(x, x.ndim - 2), x.ndim - 1)


def _upsample_bilinear2d_vec(x, output_size, align_corners, scale_factors):
    if output_size is None:
        output_size = [int(math.floor(s * f)) for s, f in zip(x.shape[-2:], scale_factors)]
    return _upsample_bilinear2d(x, output_size, align_corners)


def _pad_axis(x: Tensor, dim: int, before: int, after: int, mode: str) -> Tensor:
    n = x.shape[dim]
    if before == 0 and after == 0:
        return x
    if mode == "reflect":
        if before >= n or after >= n:
            raise ExportError(f"reflect pad {before},{after} needs more than {n} pixels")
        left = [_take(x, dim, i, i + 1) for i in range(before, 0, -1)]
        right = [_take(x, dim, n - 1 - i, n - i) for i in range(1, after + 1)]
    else:  # replicate
        left = [_take(x, dim, 0, 1)] * before
        right = [_take(x, dim, n - 1, n)] * after
    return torch.cat(left + [x] + right, dim)


def _reflection_pad2d(x, padding):
    left, right, top, bottom = padding
    x = _pad_axis(x, x.ndim - 1, left, right, "reflect")
    return _pad_axis(x, x.ndim - 2, top, bottom, "reflect")


def _replication_pad2d(x, padding):
    left, right, top, bottom = padding
    x = _pad_axis(x, x.ndim - 1, left, right, "replicate")
    return _pad_axis(x, x.ndim - 2, top, bottom, "replicate")


#: pass-1 table: ops whose backward has no ONNX translation, rewritten into slices and cats
FORWARD_DECOMPOSITIONS: dict = {
    aten.upsample_bilinear2d.default: _upsample_bilinear2d,
    aten.upsample_bilinear2d.vec: _upsample_bilinear2d_vec,
    aten.reflection_pad2d.default: _reflection_pad2d,
    aten.replication_pad2d.default: _replication_pad2d,
}


# ---------------------------------------------------------------------------------------------
# pass 2: backward rewrites
# ---------------------------------------------------------------------------------------------
def _transposed_flipped(weight: Tensor, groups: int) -> Tensor:
    """(Cout, Cin/G, kh, kw) -> (Cin, Cout/G, kh, kw), spatially flipped: the adjoint's kernel."""
    cout, cin_g, kh, kw = weight.shape
    w = weight.reshape(groups, cout // groups, cin_g, kh, kw).transpose(1, 2)
    return w.reshape(groups * cin_g, cout // groups, kh, kw).flip(2, 3)


def _convolution_backward(
    grad_output,
    input,
    weight,
    bias_sizes,
    stride,
    padding,
    dilation,
    transposed,
    output_padding,
    groups,
    output_mask,
):
    if input.ndim != 4:
        raise ExportError(f"gradient export supports 2-D convolutions only, got {input.ndim - 2}-D")
    stride, padding, dilation = list(stride), list(padding), list(dilation)
    kh, kw = weight.shape[-2:]
    grad_input = grad_weight = grad_bias = None
    if output_mask[0]:
        if transposed:
            # the adjoint of a transposed convolution is the plain convolution
            grad_input = F.conv2d(grad_output, weight, None, stride, padding, dilation, groups)
        elif stride == [1, 1] and all(
            d * (k - 1) - p >= 0 for d, k, p in zip(dilation, (kh, kw), padding)
        ):
            pad = [d * (k - 1) - p for d, k, p in zip(dilation, (kh, kw), padding)]
            grad_input = F.conv2d(
                grad_output, _transposed_flipped(weight, groups), None, 1, pad, dilation, groups
            )
        else:
            out_pad = [
                i - ((o - 1) * s - 2 * p + d * (k - 1) + 1)
                for i, o, s, p, d, k in zip(
                    input.shape[-2:], grad_output.shape[-2:], stride, padding, dilation, (kh, kw)
                )
            ]
            grad_input = F.conv_transpose2d(
                grad_output, weight, None, stride, padding, out_pad, groups, dilation
            )
    if output_mask[1]:
        if groups != 1 or transposed:
            raise ExportError(
                "gradient export: weight gradients of grouped or transposed convolutions are not "
                "supported; write modulated convolutions as input scaling + conv + demodulation"
            )
        # dW[o, i] = sum_b,y,x dY[b, o, y, x] X[b, i, s y + d k]: a conv of X by dY over the batch
        gw = F.conv2d(
            input.transpose(0, 1), grad_output.transpose(0, 1), None, dilation, padding, stride
        )
        grad_weight = gw.transpose(0, 1)[:, :, :kh, :kw]
    if output_mask[2]:
        grad_bias = grad_output.sum((0, 2, 3))
    return grad_input, grad_weight, grad_bias


def _slice_backward(grad_output, input_sizes, dim, start, end, step):
    n = input_sizes[dim]
    dim = dim % len(input_sizes)
    start = 0 if start is None else (start + n if start < 0 else start)
    end = n if end is None else (end + n if end < 0 else end)
    start, end = min(max(start, 0), n), min(max(end, start), n)
    g = grad_output
    if step != 1:
        m = g.shape[dim]
        zeros = torch.zeros_like(g)
        g = torch.stack([g] + [zeros] * (step - 1), dim + 1)
        shape = list(grad_output.shape)
        shape[dim] = m * step
        g = g.reshape(shape)
        g = _take(g, dim, 0, min(m * step, end - start))
    pad = [0, 0] * (len(input_sizes) - 1 - dim) + [start, n - start - g.shape[dim]]
    return F.pad(g, pad)


def _upsample2x_adjoint_axis(g: Tensor, dim: int) -> Tensor:
    """Adjoint of :func:`_upsample2x_axis`: (…, 2n, …) gradient -> (…, n, …).

    x[i] feeds out[2i], out[2i+1] with 3/4 and out[2i-1], out[2i+2] with 1/4; at the edges the
    clamped neighbour is x itself, so x[0] also takes 1/4 of out[0] and x[n-1] of out[2n-1].
    """
    n = g.shape[dim] // 2
    shape = list(g.shape)
    shape[dim : dim + 1] = [n, 2]
    pairs = g.reshape(shape)
    even = aten.select.int(pairs, dim + 1, 0)
    odd = aten.select.int(pairs, dim + 1, 1)
    if n == 1:
        return even + odd
    from_prev = torch.cat([_take(even, dim, 0, 1), _take(odd, dim, 0, n - 1)], dim)
    from_next = torch.cat([_take(even, dim, 1, n), _take(odd, dim, n - 1, n)], dim)
    return 0.75 * (even + odd) + 0.25 * (from_prev + from_next)


def _upsample_bilinear2d_backward(
    grad_output, output_size, input_size, align_corners, scales_h=None, scales_w=None
):
    h, w = input_size[-2], input_size[-1]
    if align_corners or list(output_size) != [2 * h, 2 * w]:
        raise ExportError(
            f"gradient export supports ×2 bilinear upsampling with align_corners=False only, "
            f"got {h}x{w} -> {list(output_size)} align_corners={align_corners}"
        )
    g = _upsample2x_adjoint_axis(grad_output, grad_output.ndim - 1)
    return _upsample2x_adjoint_axis(g, g.ndim - 2)


#: pass-2 table: backward ops without an ONNX translation
BACKWARD_DECOMPOSITIONS: dict = {
    aten.convolution_backward.default: _convolution_backward,
    aten.slice_backward.default: _slice_backward,
    aten.upsample_bilinear2d_backward.default: _upsample_bilinear2d_backward,
}


# ---------------------------------------------------------------------------------------------
# graph modules (thin adapters over the training networks)
# ---------------------------------------------------------------------------------------------
class _MaxPReLU(nn.Module):
    """``max(x, a x)``: PReLU when every slope is in [0, 1] (14 % faster GeoNet in ORT than
    its PRelu kernel, which broadcasts the slope generically)."""

    def __init__(self, weight: Tensor):
        super().__init__()
        self.register_buffer("weight", weight.detach().clone().reshape(1, -1, 1, 1))

    def forward(self, x: Tensor) -> Tensor:
        return torch.maximum(x, x * self.weight)


def _export_encoder(module: nn.Module) -> nn.Module:
    """A copy of an encoder with each per-channel PReLU of slopes in [0, 1] as ``max(x, a x)``."""
    import copy

    module = copy.deepcopy(module)
    for parent in module.modules():
        for key, child in list(parent.named_children()):
            w = getattr(child, "weight", None)
            if (
                isinstance(child, nn.PReLU)
                and w is not None
                and w.numel() > 1
                and bool(((w >= 0) & (w <= 1)).all())
            ):
                setattr(parent, key, _MaxPReLU(w))
    return module


class GeoNetGraph(nn.Module):
    """maps (B, 6, H, W) -> g."""

    def __init__(self, geonet: nn.Module):
        super().__init__()
        self.geonet = geonet

    def forward(self, maps: Tensor) -> Tensor:
        return self.geonet(maps)


class StyleNetGraph(nn.Module):
    """drawing (B, 1, H, W), maps (B, 6, H, W) -> z (B, z_dim)."""

    def __init__(self, stylenet: nn.Module):
        super().__init__()
        self.stylenet = stylenet

    def forward(self, drawing: Tensor, maps: Tensor) -> Tensor:
        return self.stylenet(drawing, maps)


class GeneratorGraph(nn.Module):
    """g, z [, maps] -> drawing in [0, 1] (ink = 1).

    ``output`` says what the wrapped generator returns: ``"drawing"`` (already in [0, 1]) or
    ``"logits"`` (a sigmoid is appended).
    """

    def __init__(self, generator: nn.Module, needs_maps: bool, output: str = "drawing"):
        super().__init__()
        self.generator = generator
        self.needs_maps = bool(needs_maps)
        self.output = output

    def forward(self, g: Tensor, z: Tensor, maps: Tensor | None = None) -> Tensor:
        y = self.generator(g, z, maps) if self.needs_maps else self.generator(g, z)
        return torch.sigmoid(y) if self.output == "logits" else y


class ExportGenerator(nn.Module):
    """``Generator.forward`` re-arranged for ONNX Runtime's blocked (NCHWc) convolutions.

    The same function as the training generator (a parity check holds them equal at export), with
    two exact rewrites:

    * a convolution over ``cat([x, maps])`` (geometry skips) is split into ``conv(x, W_x) +
      conv(maps, W_m)``: 16/32/64/128 channels stay on ORT's fast blocked path, where 22/38/70/134
      fell back to im2col (the four concat convolutions were 37 % of the lite generator's time);
    * the style modulation of an up-sampling layer is applied before the ×2 bilinear up-sampling
      (per-channel scaling commutes with it): a quarter of the multiplications.
    """

    def __init__(self, generator: nn.Module):
        super().__init__()
        self.gen = generator

    def forward(self, g: Tensor | None, z: Tensor, maps: Tensor | None = None) -> Tensor:
        gen = self.gen
        if gen.mapping is not None:
            w = gen.mapping(z)
        else:
            w = z * (z.square().mean(dim=1, keepdim=True) + 1e-8).rsqrt()
        pyramid: list[Tensor | None] = [None] * len(gen.blocks)
        if gen.geometry_skips != "none":
            level = maps
            pyramid[-1] = level
            for i in range(len(gen.blocks) - 2, -1, -1):
                level = F.avg_pool2d(level, 2)
                pyramid[i] = level
        x, img = (None if gen.const_input else g), None
        for block, m in zip(gen.blocks, pyramid):
            x, img = self._block(block, x, img, w, m)
        return torch.sigmoid(img)

    def _block(self, b, x, img, w, maps):
        if b.const is not None:
            x = b.const[None].repeat(w.shape[0], 1, 1, 1)
        x_in = x
        if b.conv0 is not None:
            x = self._layer(b.conv0, x, w)
        if b.geometry_skips == "concat":
            x = self._layer(b.conv1, x, w, maps)
        else:
            if b.spade is not None:
                x = b.spade(x, maps)
            x = self._layer(b.conv1, x, w)
        if b.skip is not None:
            y = b.skip(F.interpolate(x_in, scale_factor=2.0, mode="bilinear", align_corners=False))
            x = (y + x) * math.sqrt(0.5)
        if img is not None:
            img = F.interpolate(img, scale_factor=2.0, mode="bilinear", align_corners=False)
        if b.to_image is not None:
            y = b.to_image(x, w)
            img = y if img is None else img + y
        return x, img

    @staticmethod
    def _layer(layer, x, w, extra=None):
        styles = layer.affine(w)
        weight = layer.weight * layer.weight_gain
        c = x.shape[1]
        x = x * styles[:, :c, None, None]
        if layer.up:
            x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        y = F.conv2d(x, weight[:, :c], padding=layer.padding)
        if extra is not None:
            y = y + F.conv2d(
                extra * styles[:, c:, None, None], weight[:, c:], padding=layer.padding
            )
        dcoefs = (styles.square() @ weight.square().sum(dim=(2, 3)).t() + 1e-8).rsqrt()
        y = y * dcoefs[:, :, None, None]
        if layer.noise_mode == "const":
            y = y + layer.noise_const[: y.shape[2], : y.shape[3]] * layer.noise_strength
        elif layer.noise_mode != "off":
            raise ExportError(
                f"export needs generator noise 'const' or 'off', not {layer.noise_mode!r}"
            )
        return F.leaky_relu(y + layer.bias[None, :, None, None], 0.2) * math.sqrt(2.0)


def _fast_generator_ok(generator: nn.Module, config) -> bool:
    """Whether :class:`ExportGenerator` reproduces ``generator`` (else the plain one is exported)."""
    try:
        gen = torch.Generator().manual_seed(0)
        r = config.resolution
        maps = torch.rand(2, config.map_channels, r, r, generator=gen)
        z = torch.randn(2, config.z_dim, generator=gen)
        g = (
            torch.randn(
                2, config.g_channels, config.g_resolution, config.g_resolution, generator=gen
            )
            if config.uses_geometry
            else None
        )
        m = maps if config.generator_needs_maps else None
        with torch.no_grad():
            want = generator(g, z, m)
            got = ExportGenerator(generator)(g, z, m)
        return bool((got - want).abs().max() <= 1e-5)
    except Exception as exc:  # any structural difference: use the training forward as is
        log.warning("fast generator graph unavailable (%s); exporting the training forward", exc)
        return False


def _blur_weights(kernel_sizes: Sequence[int]) -> list[Tensor | None]:
    from linestyle.gaussian import gaussian_kernel1d

    return [
        None if k == 1 else torch.as_tensor(gaussian_kernel1d(k)).reshape(1, 1, 1, k)
        for k in kernel_sizes
    ]


def _blur(x: Tensor, taps: Tensor | None) -> Tensor:
    """Separable zero-padded Gaussian of (B, 1, H, W), the training rule (linestyle.gaussian)."""
    if taps is None:
        return x
    k = taps.shape[-1]
    x = F.conv2d(x, taps, padding=(0, k // 2))
    return F.conv2d(x, taps.reshape(1, 1, k, 1), padding=(k // 2, 0))


class EmbedLoss(nn.Module):
    """Supplementary eq. (1): ``sum_k ||GauSm_k(target) - GauSm_k(G(g; z))||_1``.

    Single-channel drawings (B, 1, H, W). The L1 norm is taken as a mean over pixels (and batch):
    the same minimiser as the paper's sum, with a scale that does not depend on resolution.
    """

    def __init__(self, generator: GeneratorGraph, kernel_sizes: Sequence[int]):
        super().__init__()
        self.generator = generator
        self.kernel_sizes = tuple(int(k) for k in kernel_sizes)
        for i, taps in enumerate(_blur_weights(self.kernel_sizes)):
            if taps is not None:
                self.register_buffer(f"taps{i}", taps, persistent=False)

    def forward(self, g: Tensor, z: Tensor, target: Tensor, maps: Tensor | None = None) -> Tensor:
        drawing = self.generator(g, z, maps)
        loss = drawing.new_zeros(())
        for i, k in enumerate(self.kernel_sizes):
            taps = None if k == 1 else getattr(self, f"taps{i}")
            loss = loss + (_blur(target, taps) - _blur(drawing, taps)).abs().mean()
        return loss


# ---------------------------------------------------------------------------------------------
# tracing
# ---------------------------------------------------------------------------------------------
def trace_embed_loss(loss: nn.Module, args: tuple[Tensor, ...]) -> torch.fx.GraphModule:
    """Pass 1: the forward loss ``loss(*args)`` as an aten graph, upsampling and padding rewritten."""
    from torch.fx.experimental.proxy_tensor import make_fx

    with torch.no_grad():
        gm = make_fx(loss, decomposition_table=FORWARD_DECOMPOSITIONS)(*args)
    _check_no_ops(gm, FORWARD_DECOMPOSITIONS, "forward pass")
    return gm


def trace_embed_grad(
    loss_graph: torch.fx.GraphModule, args: tuple[Tensor, ...], z_index: int
) -> torch.fx.GraphModule:
    """Pass 2: ``grad_and_value`` of the pass-1 graph w.r.t. input ``z_index`` -> (loss, grad)."""
    from torch.fx.experimental.proxy_tensor import make_fx

    def loss_of_z(z, *rest):
        xs = list(rest)
        xs.insert(z_index, z)
        return loss_graph(*xs)

    def loss_and_grad(*xs):
        rest = [x for i, x in enumerate(xs) if i != z_index]
        grad, value = torch.func.grad_and_value(loss_of_z)(xs[z_index], *rest)
        return value, grad

    gm = make_fx(loss_and_grad, decomposition_table=BACKWARD_DECOMPOSITIONS)(*args)
    _check_no_ops(gm, BACKWARD_DECOMPOSITIONS, "backward pass")
    return gm


def _check_no_ops(gm: torch.fx.GraphModule, table: dict, where: str) -> None:
    left = {str(n.target) for n in gm.graph.nodes if n.op == "call_function" and n.target in table}
    if left:
        raise ExportError(f"{where}: operations left undecomposed: {', '.join(sorted(left))}")


def export_onnx(
    module: nn.Module,
    args: tuple[Tensor, ...],
    path,
    input_names: list[str],
    output_names: list[str],
    dynamic_batch: bool = False,
    optimize: bool = True,
) -> None:
    """``torch.onnx.export(dynamo=True)`` at opset 18, weights inside the file (bundle.py moves them).

    ``optimize`` runs onnxscript's optimiser (constant folding, dead-code removal); ONNX Runtime
    folds constants again when it loads a graph, so it mainly decides file size and export time.

    With ``dynamic_batch`` the first axis of every input and output is named ``batch``.
    """
    dynamic_shapes = None
    if dynamic_batch:
        batch = torch.export.Dim("batch", min=1, max=1024)
        dynamic_shapes = tuple({0: batch} for _ in args)
        params = inspect.signature(module.forward).parameters.values()
        if any(p.kind is inspect.Parameter.VAR_POSITIONAL for p in params):
            dynamic_shapes = (dynamic_shapes,)  # forward(*xs): one entry holding the tuple
    quiet = [logging.getLogger(n) for n in ("onnx_ir", "onnxscript", "torch.onnx")]
    levels = [q.level for q in quiet]
    for q in quiet:  # the exporter logs every pass and the absence of torchvision
        q.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            program = _dynamo_export(
                module, args, input_names, output_names, dynamic_shapes, optimize
            )
    finally:
        for q, level in zip(quiet, levels):
            q.setLevel(level)
    program.save(str(path), external_data=False)


def _dynamo_export(module, args, input_names, output_names, dynamic_shapes, optimize):
    return torch.onnx.export(
        module,
        args,
        dynamo=True,
        opset_version=OPSET,
        input_names=input_names,
        output_names=output_names,
        dynamic_shapes=dynamic_shapes,
        optimize=optimize,
        verbose=False,
    )


@dataclass
class GraphSpec:
    """One graph to export: the traced module, example inputs and the names of its ports."""

    module: nn.Module
    args: tuple[Tensor, ...]
    inputs: list[str]
    outputs: list[str]
    dynamic_batch: bool


def generator_graph(generator: nn.Module, config, fast: bool = True) -> GeneratorGraph:
    """Wrap the training generator for export (its forward already applies the sigmoid).

    With ``fast`` the :class:`ExportGenerator` arrangement is used when it reproduces the
    training forward to 1e-5.
    """
    if fast and _fast_generator_ok(generator, config):
        generator = ExportGenerator(generator)
    return GeneratorGraph(generator, config.generator_needs_maps, "drawing")


def embed_loss_module(networks, config, fast: bool = True) -> EmbedLoss:
    """Supplementary eq. (1) over ``networks.generator`` with the config's pyramid kernels."""
    gen = generator_graph(networks.generator, config, fast=fast)
    return EmbedLoss(gen, config.pyramid_kernels).eval()


def example_inputs(networks, config, batch: int, seed: int) -> dict[str, Tensor]:
    """Random inputs of every port name: maps, drawing, target (sparse ink), g = GeoNet(maps), z."""
    gen = torch.Generator().manual_seed(seed)
    r, c = config.resolution, config.map_channels
    maps = torch.rand(batch, c, r, r, generator=gen)
    maps[:, 2] = maps[:, 2] * 2 - 1  # dwkr is signed
    out = {
        "maps": maps,
        "drawing": (torch.rand(batch, 1, r, r, generator=gen) > 0.9).float(),
        "target": (torch.rand(batch, 1, r, r, generator=gen) > 0.9).float(),
        "z": torch.randn(batch, config.z_dim, generator=gen),
    }
    with torch.no_grad():
        out["g"] = networks.geonet(maps) if networks.geonet is not None else None
    return out


def generator_inputs(config) -> list[str]:
    """Input names of the generator graphs for a config, in order."""
    names = ["g"] if config.uses_geometry else []
    names.append("z")
    if config.generator_needs_maps:
        names.append("maps")
    return names


class _GeneratorPorts(nn.Module):
    """The generator with positional inputs named by :func:`generator_inputs`."""

    def __init__(self, gen: GeneratorGraph, names: list[str]):
        super().__init__()
        self.gen, self.names = gen, list(names)

    def forward(self, *xs: Tensor) -> Tensor:
        kw = dict(zip(self.names, xs))
        return self.gen(kw.get("g"), kw["z"], kw.get("maps"))


class _EmbedLossPorts(nn.Module):
    def __init__(self, loss: EmbedLoss, names: list[str]):
        super().__init__()
        self.loss, self.names = loss, list(names)

    def forward(self, *xs: Tensor) -> Tensor:
        kw = dict(zip(self.names, xs))
        return self.loss(kw.get("g"), kw["z"], kw["target"], kw.get("maps"))


def embed_inputs(config) -> list[str]:
    """Input names of the embedding graphs, in order."""
    names = generator_inputs(config)
    names.insert(names.index("z") + 1, "target")
    return names


def graph_specs(networks, config, gradient: bool = True, seed: int = 0) -> dict[str, GraphSpec]:
    """Everything to export: ``geonet``, ``stylenet``, ``generator`` [, ``embed_loss``,
    ``embed_grad``], each with example inputs (batch 2 for the forward graphs, 1 for embedding)."""
    ex = example_inputs(networks, config, 2, seed)
    specs: dict[str, GraphSpec] = {}
    if networks.geonet is not None:
        specs["geonet"] = GraphSpec(
            GeoNetGraph(_export_encoder(networks.geonet)).eval(),
            (ex["maps"],),
            ["maps"],
            ["g"],
            True,
        )
    specs["stylenet"] = GraphSpec(
        StyleNetGraph(_export_encoder(networks.stylenet)).eval(),
        (ex["drawing"], ex["maps"]),
        ["drawing", "maps"],
        ["z"],
        True,
    )
    names = generator_inputs(config)
    gen = generator_graph(networks.generator, config).eval()
    specs["generator"] = GraphSpec(
        _GeneratorPorts(gen, names), tuple(ex[n] for n in names), names, ["drawing"], True
    )
    if gradient:
        ex1 = example_inputs(networks, config, 1, seed + 7)
        names = embed_inputs(config)
        args = tuple(ex1[n] for n in names)
        loss = _EmbedLossPorts(embed_loss_module(networks, config), names)
        gm1 = trace_embed_loss(loss, args)
        gm2 = trace_embed_grad(gm1, args, names.index("z"))
        specs["embed_loss"] = GraphSpec(gm1, args, names, ["loss"], False)
        specs["embed_grad"] = GraphSpec(gm2, args, names, ["loss", "grad"], False)
    return specs
