"""The learned style space on the CPU: ONNX Runtime sessions over a model bundle (no torch).

>>> import linestyle as ls
>>> model = ls.load_model("bundle/")                    # doctest: +SKIP
>>> g = model.encode_geometry(maps.data)                # (6, H, W) -> (C, H/16, W/16)
>>> z = model.encode_style(drawing, maps.data)          # (H, W) ink = 1 -> (z_dim,)
>>> frame = model.generate(g, z, maps.data)             # -> (H, W) drawing in [0, 1]

Every method takes one frame (``maps (6, H, W)``, ``drawing (H, W)``, ``g (C, h, w)``, ``z (z_dim,)``)
or a batch (a leading axis ``B``); the result has the same form. A single ``z`` (or ``g``) is broadcast
over a batch of the other. ``maps`` must be passed to :meth:`Model.generate` and the embedding
methods when the bundle's generator re-injects geometry maps (``model.needs_maps``; the ``lite``
config does) — passing it always is harmless.

Sessions are created once per graph (lazily, on first use) with ``intra_op_num_threads = threads``
and all graph optimisations.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bundle import GRAPH_FILES, Bundle, open_bundle
from .errors import BundleError
from .selection import Selection, add_selected, preset_weights

__all__ = ["load_model", "Model", "PCA", "DEFAULT_MODEL_DIR"]

#: where the shipped default bundle lives inside the package
DEFAULT_MODEL_DIR = Path(__file__).resolve().parent / "models" / "default"


@dataclass(frozen=True)
class PCA:
    """Principal axes of training codes: ``z ≈ mean + coeffs @ components``."""

    mean: np.ndarray  # (z_dim,) float32
    components: np.ndarray  # (K, z_dim) float32, orthonormal rows
    variance: np.ndarray  # (K,) float32, variance along each axis

    def project(self, z: np.ndarray) -> np.ndarray:
        """Coefficients (..., K) of codes (..., z_dim)."""
        return (np.asarray(z, np.float32) - self.mean) @ self.components.T

    def reconstruct(self, coeffs: np.ndarray) -> np.ndarray:
        """Codes (..., z_dim) from coefficients (..., K)."""
        return self.mean + np.asarray(coeffs, np.float32) @ self.components


def load_model(
    path: str | os.PathLike | None = None,
    threads: int | None = None,
    verify: bool = True,
    spin: bool = False,
) -> Model:
    """Open a model bundle (folder or ``.zip``); ``None`` is the default bundle shipped with
    linestyle.

    Parameters
    ----------
    path : bundle folder or ``.zip`` (``linestyle-export`` writes them); None: the bundled default.
    threads : ONNX Runtime intra-op threads per session (default: ``os.cpu_count()``).
    verify : check every file's sha256 against the manifest.
    spin : let ONNX Runtime's threads busy-wait between operators (a little lower latency on an
        idle machine; off by default because spinning threads take the cores from the map and
        stroke stages that run between network calls, and from other processes).

    Raises
    ------
    BundleError : no default bundle installed, missing / corrupt / foreign bundle, checksum
        mismatch, other format version.
    """
    if path is None:
        if not (DEFAULT_MODEL_DIR / "manifest.json").is_file():
            raise BundleError(
                f"{DEFAULT_MODEL_DIR}: no default model is installed in this linestyle yet; "
                "pass a bundle with --model / load_model(path) (linestyle-export writes one)"
            )
        path = DEFAULT_MODEL_DIR
    return Model(open_bundle(path, verify=verify), threads=threads, spin=spin)


class Model:
    """GeoNet, StyleNet, the generator and the embedding loss / gradient of one bundle."""

    def __init__(self, bundle: Bundle, threads: int | None = None, spin: bool = False):
        self.bundle = bundle
        self.spin = bool(spin)
        self.manifest = bundle.manifest
        self.threads = int(threads) if threads else (os.cpu_count() or 1)
        self._sessions: dict[str, object] = {}
        m = self.manifest
        self.resolution = int(m["resolution"])
        #: values of the generator's own code (the network input)
        self.net_z_dim = int(m["z_dim"])
        style_code = m.get("style_code") if isinstance(m.get("style_code"), dict) else {}
        #: line selection (issue 22): the code's last 13 values, or None (the code is z alone)
        self.selection: Selection | None = Selection.from_manifest(
            style_code.get("selection"), self.net_z_dim, str(bundle.source)
        )
        #: values of a style code as keyframes, sidecars and presets hold it
        self.z_dim = self.selection.code_dim if self.selection else self.net_z_dim
        self.map_channels = int(m["map_channels"])
        gen = m.get("generator", {})
        self.needs_maps = bool(gen.get("needs_maps", False))
        self.uses_geometry = bool(gen.get("uses_geometry", True))
        codes = bundle.codes()
        names = list(m.get("presets", []))
        pc = codes.get("preset_codes")
        self.presets: dict[str, np.ndarray] = (
            {n: self._preset_code(n, pc[i]) for i, n in enumerate(names)} if pc is not None else {}
        )
        self.pca: PCA | None = (
            PCA(codes["pca_mean"], codes["pca_components"], codes["pca_variance"])
            if "pca_components" in codes
            else None
        )

    def _preset_code(self, name: str, code: np.ndarray) -> np.ndarray:
        """A preset's full style code: a generator code alone gets the line selection its name
        gives (``"sc0-rv1-ar3"``: those families from those levels; contours otherwise)."""
        code = np.asarray(code, np.float32).reshape(-1)
        if self.selection is not None and code.size == self.net_z_dim:
            code = np.concatenate([code, preset_weights(name)])
        return code

    def full_code(self, z, weights=None) -> np.ndarray:
        """A style code of this bundle from a generator code ``z`` (net_z_dim values, or a batch)
        and selection ``weights`` (13 values; default none selected). Without line selection,
        ``z`` itself."""
        z = np.asarray(z, np.float32)
        if self.selection is None or z.shape[-1] == self.z_dim:
            return z
        if weights is None:
            weights = np.zeros(z.shape[:-1] + (self.selection.size,), np.float32)
        w = np.broadcast_to(np.asarray(weights, np.float32), z.shape[:-1] + (self.selection.size,))
        return np.concatenate([z, w], axis=-1)

    def selection_weights(self, code) -> np.ndarray | None:
        """The line-selection weights of a style code (or batch), None without line selection."""
        if self.selection is None:
            return None
        c = np.asarray(code, np.float32)
        if c.shape[-1] != self.z_dim:
            return np.zeros(c.shape[:-1] + (self.selection.size,), np.float32)
        return c[..., self.net_z_dim :]

    def needs_bands(self, codes) -> bool:
        """Whether drawing these codes needs the frames' line-selection bands (a band they draw)."""
        w = self.selection_weights(codes)
        return w is not None and bool(self.selection.groups(w))

    # ---- properties ---------------------------------------------------------------------------
    @property
    def path(self) -> Path:
        return self.bundle.source

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels the networks work at."""
        return (self.resolution, self.resolution)

    @property
    def normalisation(self) -> dict:
        """Geometry-map normalisation the model was trained with (scales rule, clip ranges)."""
        return dict(self.manifest.get("normalisation", {}))

    @property
    def embedding_settings(self) -> dict:
        """The manifest's ``embedding`` table (loss, pyramid kernels, optional ``code_prior``)."""
        table = self.manifest.get("embedding", {})
        return dict(table) if isinstance(table, dict) else {}

    @property
    def channels(self) -> list[str]:
        return list(self.manifest.get("channels", []))

    @property
    def has_gradient(self) -> bool:
        """Whether the bundle ships ``embed_grad.onnx`` (else embedding is gradient-free)."""
        return self.bundle.has_graph("embed_grad")

    @property
    def default_preset(self) -> str | None:
        name = self.manifest.get("default_preset")
        return name if name in self.presets else next(iter(self.presets), None)

    def summary(self) -> dict:
        """JSON-able description (``linestyle info BUNDLE``)."""
        m = self.manifest
        prov = m.get("provenance", {})
        parity = m.get("parity") or {}
        grad = parity.get("embed_grad", {})
        weights = self.bundle.file(m.get("weights", {}).get("file", "weights.bin"))
        size = sum(p.stat().st_size for p in self.bundle.root.iterdir() if p.is_file())
        return {
            "bundle": str(self.path),
            "format": m.get("format_version"),
            "config": prov.get("config_name"),
            "step": prov.get("step"),
            "resolution": f"{self.resolution}x{self.resolution}",
            "channels": ", ".join(self.channels),
            "z_dim": self.z_dim,
            "g_shape": m.get("g_shape"),
            "needs_maps": self.needs_maps,
            "graphs": ", ".join(m.get("graphs", {})),
            "gradient": self.has_gradient,
            "presets": f"{len(self.presets)} ({', '.join(list(self.presets)[:6])}"
            + (", ..." if len(self.presets) > 6 else "")
            + ")",
            "pca": None if self.pca is None else len(self.pca.variance),
            "normalisation": m.get("normalisation", {}).get("source"),
            "parity": None
            if not parity
            else ", ".join(
                f"{k} {v.get('max_abs', v.get('rel_error', float('nan'))):.1e}"
                for k, v in parity.items()
                if isinstance(v, dict)
            ),
            "grad_error": grad.get("rel_error"),
            "size_bytes": size,
            "weights_bytes": weights.stat().st_size if weights.is_file() else None,
            "commit": prov.get("commit"),
            "exported": prov.get("exported"),
        }

    def __repr__(self) -> str:
        return f"Model({str(self.path)!r}, {self.resolution}², z_dim={self.z_dim})"

    # ---- sessions -----------------------------------------------------------------------------
    def session(self, name: str):
        """The ONNX Runtime session of graph ``name`` (created on first use, then reused)."""
        sess = self._sessions.get(name)
        if sess is None:
            import onnxruntime as ort

            path = self.bundle.graph(name)
            opts = ort.SessionOptions()
            opts.intra_op_num_threads = self.threads
            opts.inter_op_num_threads = 1
            opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
            opts.add_session_config_entry(
                "session.intra_op.allow_spinning", "1" if self.spin else "0"
            )
            try:
                sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
            except Exception as exc:  # onnxruntime raises its own exception types
                first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
                raise BundleError(
                    f"{self.bundle.where(GRAPH_FILES[name])}: ONNX Runtime cannot load it "
                    f"({first}); re-export the bundle"
                ) from None
            self._sessions[name] = sess
        return sess

    def _inputs(self, name: str) -> list[str]:
        return list(self.manifest["graphs"][name]["inputs"])

    # ---- input checks -------------------------------------------------------------------------
    def _maps(self, maps, what: str = "maps") -> tuple[np.ndarray, bool]:
        a = np.asarray(getattr(maps, "data", maps), dtype=np.float32)
        single = a.ndim == 3
        if single:
            a = a[None]
        r, c = self.resolution, self.map_channels
        if a.ndim != 4 or a.shape[1] != c:
            raise BundleError(
                f"{what} have shape {tuple(np.shape(a))}, the model {self.path} expects "
                f"({c}, H, W) or (B, {c}, H, W) geometry maps"
            )
        if a.shape[2:] != (r, r):
            raise BundleError(
                f"{what} are {a.shape[3]}x{a.shape[2]} but the model {self.path} works at "
                f"{r}x{r}; compute them with size=({r}, {r})"
            )
        return np.ascontiguousarray(a), single

    def _drawing(self, drawing, what: str = "drawing") -> tuple[np.ndarray, bool]:
        a = np.asarray(drawing, dtype=np.float32)
        single = a.ndim == 2 or (a.ndim == 3 and a.shape[0] == 1)
        if a.ndim == 2:
            a = a[None, None]
        elif a.ndim == 3:
            a = a[:, None]
        r = self.resolution
        if a.ndim != 4 or a.shape[1] != 1:
            raise BundleError(
                f"{what} has shape {tuple(np.shape(drawing))}; expected (H, W) or (B, H, W) "
                "with ink = 1"
            )
        if a.shape[2:] != (r, r):
            raise BundleError(
                f"{what} is {a.shape[3]}x{a.shape[2]} but the model {self.path} works at "
                f"{r}x{r}; conform it to the model size first"
            )
        return np.ascontiguousarray(a), single

    def _g(self, g) -> tuple[np.ndarray, bool]:
        a = np.asarray(g, dtype=np.float32)
        single = a.ndim == 3
        if single:
            a = a[None]
        want = self.manifest.get("g_shape")
        if a.ndim != 4 or (want and list(a.shape[1:]) != list(want)):
            raise BundleError(
                f"geometry feature g has shape {tuple(np.shape(g))}, the model {self.path} "
                f"expects {tuple(want or ())} (from model.encode_geometry)"
            )
        return np.ascontiguousarray(a), single

    def _z(self, z) -> tuple[np.ndarray, bool]:
        """The generator's part of style codes (a full code or the generator's code alone)."""
        a = np.asarray(z, dtype=np.float32)
        single = a.ndim == 1
        if single:
            a = a[None]
        if a.ndim != 2 or a.shape[1] not in (self.z_dim, self.net_z_dim):
            raise BundleError(
                f"style code has shape {tuple(np.shape(z))}, the model {self.path} expects "
                f"({self.z_dim},) or (B, {self.z_dim})"
            )
        return np.ascontiguousarray(a[:, : self.net_z_dim]), single

    @staticmethod
    def _broadcast(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        sizes = {len(a) for a in arrays.values()}
        if len(sizes - {1}) > 1:
            raise BundleError(
                "batch sizes differ: " + ", ".join(f"{k} has {len(a)}" for k, a in arrays.items())
            )
        b = max(sizes)
        return {k: (np.repeat(a, b, 0) if len(a) == 1 and b > 1 else a) for k, a in arrays.items()}

    def _generator_feeds(self, name, g, z, maps, extra=None) -> tuple[dict, bool]:
        feeds: dict[str, np.ndarray] = {}
        singles = []
        if "g" in self._inputs(name):
            if g is None:
                raise BundleError(f"the model {self.path} needs g = model.encode_geometry(maps)")
            feeds["g"], s = self._g(g)
            singles.append(s)
        feeds["z"], s = self._z(z)
        singles.append(s)
        if "maps" in self._inputs(name):
            if maps is None:
                raise BundleError(
                    f"the model {self.path} re-injects geometry maps in its generator: "
                    "pass maps (6, H, W) as well"
                )
            feeds["maps"], s = self._maps(maps)
            singles.append(s)
        if extra:
            for k, (a, s) in extra.items():
                feeds[k] = a
                singles.append(s)
        return self._broadcast(feeds), all(singles)

    # ---- the networks -------------------------------------------------------------------------
    def encode_geometry(self, maps) -> np.ndarray:
        """g = GeoNet(maps): (6, H, W) -> (C, H/16, W/16), or (B, 6, H, W) -> (B, C, h, w).

        ``maps`` may be a :class:`~linestyle.maps.GeometryMaps` (its ``.data`` is used).
        """
        if not self.uses_geometry:
            raise BundleError(
                f"the model {self.path} has no GeoNet (its generator starts from "
                "a constant); pass g=None to generate"
            )
        a, single = self._maps(maps)
        (g,) = self.session("geonet").run(None, {"maps": a})
        return g[0] if single else g

    def encode_style(self, drawing, maps, bands=None) -> np.ndarray:
        """z = StyleNet(drawing, maps): drawing (H, W) ink = 1 and maps (6, H, W) -> (z_dim,);
        batches (B, H, W) and (B, 6, H, W) -> (B, z_dim).

        With line selection (``model.selection``), the code also holds the drawing's selection
        weights, fitted on the frame's ``bands`` (:func:`linestyle.selection.frame_bands`;
        required then)."""
        d, s1 = self._drawing(drawing)
        m, s2 = self._maps(maps)
        feeds = self._broadcast({"drawing": d, "maps": m})
        (z,) = self.session("stylenet").run(None, feeds)
        if self.selection is not None:
            if bands is None:
                raise BundleError(
                    f"the model {self.path} fits each drawing's line selection on the frame's "
                    "NPR lines: pass bands=linestyle.selection.frame_bands(seq, t, model.size)"
                )
            b = np.asarray(bands, np.float32)
            if b.ndim == 3:
                b = b[None]
            b = np.broadcast_to(b, (len(d),) + b.shape[1:])
            w = np.stack([self.selection.fit(d[i, 0], b[i]) for i in range(len(d))])
            z = np.concatenate([z, np.broadcast_to(w, (len(z), w.shape[1]))], axis=1)
        return z[0] if (s1 and s2) else z

    def generate(self, g, z, maps=None, bands=None) -> np.ndarray:
        """Drawing G(g; z) in [0, 1], ink = 1: (H, W) for one frame, (B, H, W) for a batch.

        With line selection, codes whose selection weights are not all 0 add the selected bands'
        lines of each frame (``bands``: (13, H, W) or (B, 13, H, W), required then)."""
        feeds, single = self._generator_feeds("generator", g, z, maps)
        (img,) = self.session("generator").run(None, feeds)
        img = img[:, 0]
        if self.needs_bands(z):
            if bands is None:
                raise BundleError(
                    f"these style codes select NPR line families (the model {self.path} has line "
                    "selection): pass bands=linestyle.selection.frame_bands(seq, t, model.size)"
                )
            b = np.asarray(bands, np.float32)
            b = np.broadcast_to(b if b.ndim == 4 else b[None], (len(img),) + b.shape[-3:])
            img = add_selected(self, img, z, b)
        return img[0] if single else img

    # ---- keyframe embedding (supplementary §2) --------------------------------------------------
    def _embed_feeds(self, name: str, g, z, target, maps) -> dict:
        t, _ = self._drawing(target, "target drawing")
        feeds, _ = self._generator_feeds(name, g, z, maps, {"target": (t, True)})
        if len(feeds["z"]) != 1:
            raise BundleError("the embedding graphs take one frame at a time (batch 1)")
        return feeds

    def embed_loss(self, g, z, target, maps=None) -> float:
        """Supplementary eq. (1): ``sum_k mean|GauSm_k(target) - GauSm_k(G(g; z))|`` (one frame)."""
        (loss,) = self.session("embed_loss").run(
            None, self._embed_feeds("embed_loss", g, z, target, maps)
        )
        return float(loss)

    def embed_loss_and_grad(self, g, z, target, maps=None) -> tuple[float, np.ndarray]:
        """The loss of :meth:`embed_loss` and its gradient d loss / d z, shaped like ``z``."""
        feeds = self._embed_feeds("embed_grad", g, z, target, maps)
        loss, grad = self.session("embed_grad").run(None, feeds)
        return float(loss), grad.reshape(np.shape(z)).astype(np.float32)

    def embed(self, drawing, maps, **kw):
        """Keyframe embedding of ``drawing`` over ``maps`` (see :func:`linestyle.embed.embed`)."""
        from .embed import embed

        return embed(self, drawing, maps, **kw)
