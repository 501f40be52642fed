"""Style keyframes: time code → style code ``z``, interpolated over the shot (paper §5).

The artist picks a few frames, draws (or edits an NPR drawing) at each, and each drawing is embedded
into the learned style space; every other frame takes the code interpolated linearly between its two
neighbouring keyframes. Outside the first and last keyframe the code is held (default) or extrapolated
linearly from the first/last segment, as in the paper's "linear interpolation/extrapolation of z in the
keyframe set". ``ease=True`` replaces the linear blend weight by smoothstep for softer transitions.

>>> import numpy as np
>>> keys = Keyframes({0: np.zeros(2), 10: np.ones(2)})
>>> keys.at(5).tolist()
[0.5, 0.5]
>>> keys.at(20).tolist(), keys.at(20, extrapolate="linear").tolist()
([1.0, 1.0], [2.0, 2.0])

Every keyframe belongs to a *line set* (:mod:`linestyle.linesets`; ``line_set=""`` is the default
set, everything no set claims): two sets may have keyframes at the same frame, and interpolation
runs over one set at a time (:meth:`Keyframes.of_set`).

A :class:`Keyframes` is stored in a shot's sidecar layer by :mod:`linestyle.usd` and in JSON by
:meth:`Keyframes.to_json`; both keep the codes as float32 bit for bit, so every process of a render
farm interpolates the same codes.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import KeyframeError

__all__ = ["Keyframe", "Keyframes", "check_time_in_range", "file_sha256", "smoothstep"]

TIME_EPS = 1e-6  # two keyframe times closer than this are the same keyframe
JSON_FORMAT = "linestyle.keyframes"
JSON_VERSION = 1
EXTRAPOLATE = ("hold", "linear")


def smoothstep(u: np.ndarray) -> np.ndarray:
    """``3u² − 2u³`` on [0, 1]: zero slope at both keyframes (values outside are clipped)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def file_sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes (the drawing hash stored with a keyframe)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fmt_time(t: float) -> str:
    return str(int(t)) if float(t).is_integer() else f"{t:g}"


def _in_set(line_set: str) -> str:
    return f" of line set {line_set!r}" if line_set else ""


def check_time_in_range(t: float, first: float, last: float, source: str = "the shot") -> float:
    """Return ``t``; raise KeyframeError if it lies outside the shot's ``[first, last]``."""
    t = float(t)
    if not math.isfinite(t) or t < first - TIME_EPS or t > last + TIME_EPS:
        raise KeyframeError(
            f"{source}: keyframe at frame {_fmt_time(t)} is outside the shot "
            f"({_fmt_time(first)}..{_fmt_time(last)}); pick a frame in that range"
        )
    return t


def _jsonable(value):
    """``json.dumps`` default for numpy scalars/arrays and dataclass-like reports."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    for method in ("as_dict", "to_dict"):  # EmbedReport.as_dict, StyleSettings.to_dict
        if callable(getattr(value, method, None)):
            return getattr(value, method)()
    if hasattr(value, "__dataclass_fields__"):
        from dataclasses import asdict

        return asdict(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _normalise_report(report) -> dict | None:
    """Reports are stored as JSON: keep exactly what survives a JSON round trip."""
    if report is None:
        return None
    if not isinstance(report, Mapping):
        report = _jsonable(report)
    try:
        return json.loads(json.dumps(report, default=_jsonable))
    except (TypeError, ValueError) as exc:
        raise KeyframeError(f"embedding report is not JSON serialisable ({exc})") from None


def _normalise_appearance(appearance) -> dict | None:
    if appearance is None:
        return None
    if hasattr(appearance, "to_dict"):
        appearance = appearance.to_dict()
    if not isinstance(appearance, Mapping):
        raise KeyframeError(
            f"a keyframe appearance is a dict (Appearance.to_dict()); got {type(appearance).__name__}"
        )
    try:
        return json.loads(json.dumps(dict(appearance)))
    except (TypeError, ValueError) as exc:
        raise KeyframeError(f"keyframe appearance is not JSON serialisable ({exc})") from None


@dataclass(frozen=True, eq=False)
class Keyframe:
    """One keyframe: a time code and a style code, with where the code came from.

    time : time code of the shot.
    code : (z_dim,) float32, read-only.
    drawing : path of the drawing the code was embedded from, or None (code given directly).
    drawing_hash : hex sha256 of that drawing file when it was embedded, or None.
    report : the embedding report (loss, iterations, seconds, method) as a JSON-able dict, or None.
    appearance : the keyframe's stroke appearance as a JSON-able dict
        (:meth:`linestyle.strokes.appearance.Appearance.to_dict`), or None (not learned).
    line_set : the line set the keyframe belongs to ("" = the default set).
    model_fingerprint : fingerprint of the model bundle the code was embedded with
        (:func:`linestyle.render.model_fingerprint`), or None (unknown). A code only means something
        to the model it came from: with another model the drawing is re-embedded.
    """

    time: float
    code: np.ndarray
    drawing: str | None = None
    drawing_hash: str | None = None
    report: dict | None = None
    appearance: dict | None = None
    line_set: str = ""
    model_fingerprint: str | None = None

    def __eq__(self, other) -> bool:
        if not isinstance(other, Keyframe):
            return NotImplemented
        return (
            self.time == other.time
            and self.code.shape == other.code.shape
            and bool(np.array_equal(self.code, other.code))
            and self.drawing == other.drawing
            and self.drawing_hash == other.drawing_hash
            and self.report == other.report
            and self.appearance == other.appearance
            and self.line_set == other.line_set
            and self.model_fingerprint == other.model_fingerprint
        )

    __hash__ = None  # mutable-looking numpy payload: not hashable

    def to_dict(self) -> dict:
        return {
            "time": self.time,
            "code": [float(v) for v in self.code],
            "drawing": self.drawing,
            "drawing_hash": self.drawing_hash,
            "report": self.report,
            "appearance": self.appearance,
            "line_set": self.line_set,
            "model_fingerprint": self.model_fingerprint,
        }


class Keyframes:
    """An ordered set of style keyframes and how to interpolate between them.

    Parameters
    ----------
    keys : ``{time: code}`` (codes array-like of length z_dim, or :class:`Keyframe`), an iterable of
        :class:`Keyframe`, another :class:`Keyframes`, or None for an empty set.
    z_dim : length of every code (the model's ``z_dim``); None = taken from the first keyframe.
    extrapolate : ``"hold"`` (default) keeps the first/last code outside the keyframes;
        ``"linear"`` continues the first/last segment.
    ease : blend between neighbouring keyframes with smoothstep instead of linearly.
    """

    def __init__(
        self,
        keys: Mapping | Iterable[Keyframe] | Keyframes | None = None,
        *,
        z_dim: int | None = None,
        extrapolate: str | None = None,
        ease: bool | None = None,
    ):
        if isinstance(keys, Keyframes):  # a copy keeps the source's settings unless given
            z_dim = keys.z_dim if z_dim is None else z_dim
            extrapolate = keys.extrapolate if extrapolate is None else extrapolate
            ease = keys.ease if ease is None else ease
        extrapolate = "hold" if extrapolate is None else extrapolate
        self._z_dim: int | None = None if z_dim is None else self._valid_z_dim(z_dim)
        self.extrapolate = extrapolate
        self.ease = bool(ease)
        self._keys: list[Keyframe] = []
        if keys is None:
            return
        if isinstance(keys, Mapping):
            for t, value in keys.items():
                if isinstance(value, Keyframe):
                    self.add(
                        t,
                        value.code,
                        value.drawing,
                        value.drawing_hash,
                        value.report,
                        value.appearance,
                        line_set=value.line_set,
                        model_fingerprint=value.model_fingerprint,
                    )
                else:
                    self.add(t, value)
        else:
            for key in keys:
                if not isinstance(key, Keyframe):
                    raise KeyframeError(
                        f"expected Keyframe objects or a {{time: code}} mapping, got "
                        f"{type(key).__name__}"
                    )
                self.add(
                    key.time,
                    key.code,
                    key.drawing,
                    key.drawing_hash,
                    key.report,
                    key.appearance,
                    line_set=key.line_set,
                    model_fingerprint=key.model_fingerprint,
                )

    # -- properties ---------------------------------------------------------------------------
    @staticmethod
    def _valid_z_dim(z_dim) -> int:
        try:
            value = int(z_dim)
        except (TypeError, ValueError):
            raise KeyframeError(f"z_dim {z_dim!r} is not a positive integer") from None
        if value <= 0 or value != z_dim:
            raise KeyframeError(f"z_dim {z_dim!r} is not a positive integer")
        return value

    @property
    def z_dim(self) -> int | None:
        """Length of every style code (None while empty and not given)."""
        return self._z_dim

    @property
    def extrapolate(self) -> str:
        return self._extrapolate

    @extrapolate.setter
    def extrapolate(self, value: str) -> None:
        if value not in EXTRAPOLATE:
            raise KeyframeError(f"extrapolate={value!r}: choose 'hold' or 'linear'")
        self._extrapolate = value

    @property
    def times(self) -> list[float]:
        """Keyframe time codes, increasing (a time repeats when several line sets key it)."""
        return [k.time for k in self._keys]

    @property
    def line_sets(self) -> list[str]:
        """The line sets that have keyframes here, sorted ("" = the default set)."""
        return sorted({k.line_set for k in self._keys})

    def of_set(self, line_set: str = "") -> Keyframes:
        """The keyframes of one line set (same interpolation settings)."""
        out = Keyframes(z_dim=self._z_dim, extrapolate=self.extrapolate, ease=self.ease)
        out._keys = [k for k in self._keys if k.line_set == line_set]
        return out

    @property
    def codes(self) -> np.ndarray:
        """(n, z_dim) float32 codes in time order (a copy)."""
        if not self._keys:
            return np.zeros((0, self._z_dim or 0), np.float32)
        return np.stack([k.code for k in self._keys]).astype(np.float32)

    # -- container protocol -------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._keys)

    def __iter__(self) -> Iterator[Keyframe]:
        return iter(list(self._keys))

    def __bool__(self) -> bool:
        return bool(self._keys)

    def _index(self, t: float, line_set: str = "") -> int | None:
        t = float(t)
        for i, key in enumerate(self._keys):
            if abs(key.time - t) < TIME_EPS and key.line_set == line_set:
                return i
        return None

    @staticmethod
    def _lookup(key) -> tuple[float, str]:
        """``t`` (the default set) or ``(t, line_set)``."""
        if isinstance(key, tuple) and len(key) == 2:
            return key[0], Keyframes._line_set(key[1])
        return key, ""

    def __contains__(self, key) -> bool:
        try:
            return self._index(*self._lookup(key)) is not None
        except (TypeError, ValueError, KeyframeError):
            return False

    def __getitem__(self, key) -> Keyframe:
        """The keyframe at ``t`` of the default set, or at ``(t, line_set)``."""
        i = self._index(*self._lookup(key))
        if i is None:
            raise KeyError(key)
        return self._keys[i]

    def get(self, t: float, default=None, line_set: str = "") -> Keyframe | None:
        i = self._index(t, line_set)
        return default if i is None else self._keys[i]

    def items(self) -> list[tuple[float, np.ndarray]]:
        return [(k.time, k.code) for k in self._keys]

    def __eq__(self, other) -> bool:
        if not isinstance(other, Keyframes):
            return NotImplemented
        return (
            self._keys == other._keys
            and self.z_dim == other.z_dim
            and self.extrapolate == other.extrapolate
            and self.ease == other.ease
        )

    __hash__ = None

    def __repr__(self) -> str:
        times = ", ".join(
            _fmt_time(k.time) + (f"@{k.line_set}" if k.line_set else "") for k in self._keys
        )
        extra = f", extrapolate={self.extrapolate!r}" if self.extrapolate != "hold" else ""
        extra += ", ease=True" if self.ease else ""
        return f"Keyframes([{times}], z_dim={self.z_dim}{extra})"

    def copy(self) -> Keyframes:
        return Keyframes(self)

    # -- editing ------------------------------------------------------------------------------
    def _code(self, code, t: float) -> np.ndarray:
        arr = np.asarray(code, dtype=np.float32)
        if arr.ndim == 2 and arr.shape[0] == 1:  # a batch of one, as models return it
            arr = arr[0]
        if arr.ndim != 1 or arr.size == 0:
            raise KeyframeError(
                f"code for frame {_fmt_time(t)} has shape {arr.shape}; expected a vector of "
                f"{self._z_dim or 'z_dim'} values"
            )
        if self._z_dim is not None and arr.size != self._z_dim:
            raise KeyframeError(
                f"code for frame {_fmt_time(t)} has {arr.size} values but the style codes have "
                f"{self._z_dim} (z_dim); embed it with the same model"
            )
        if not np.all(np.isfinite(arr)):
            raise KeyframeError(f"code for frame {_fmt_time(t)} holds NaN or infinite values")
        arr = arr.copy()
        arr.flags.writeable = False
        return arr

    @staticmethod
    def _time(t) -> float:
        try:
            value = float(t)
        except (TypeError, ValueError):
            raise KeyframeError(f"keyframe time {t!r} is not a number") from None
        if not math.isfinite(value):
            raise KeyframeError(f"keyframe time {t!r} is not finite")
        return value

    def add(
        self,
        t: float,
        code,
        drawing: str | os.PathLike | None = None,
        drawing_hash: str | None = None,
        report=None,
        appearance=None,
        *,
        line_set: str = "",
        model_fingerprint: str | None = None,
    ) -> Keyframe | None:
        """Set the keyframe of ``line_set`` at ``t`` (replacing one already there); return the
        replaced one or None.

        ``appearance``: the stroke appearance learned from the drawing (a JSON-able dict or an
        :class:`~linestyle.strokes.appearance.Appearance`), stored beside the code."""
        t = self._time(t)
        arr = self._code(code, t)
        line_set = self._line_set(line_set)
        key = Keyframe(
            time=t,
            code=arr,
            drawing=None if drawing is None else os.fspath(drawing),
            drawing_hash=drawing_hash or None,
            report=_normalise_report(report),
            appearance=_normalise_appearance(appearance),
            line_set=line_set,
            model_fingerprint=str(model_fingerprint) if model_fingerprint else None,
        )
        if self._z_dim is None:
            self._z_dim = int(arr.size)
        i = self._index(t, line_set)
        if i is not None:
            old = self._keys[i]
            self._keys[i] = Keyframe(
                old.time,
                arr,
                key.drawing,
                key.drawing_hash,
                key.report,
                key.appearance,
                line_set=line_set,
                model_fingerprint=key.model_fingerprint,
            )
            return old
        self._keys.append(key)
        self._keys.sort(key=lambda k: (k.time, k.line_set))
        return None

    @staticmethod
    def _line_set(name) -> str:
        if name is None or name == "default":
            return ""
        if not isinstance(name, str):
            raise KeyframeError(f"line set {name!r} is not a name")
        return name

    def replace(
        self,
        t: float,
        code,
        drawing=None,
        drawing_hash=None,
        report=None,
        *,
        line_set: str = "",
        model_fingerprint: str | None = None,
    ) -> Keyframe:
        """Replace the existing keyframe at ``t``; return the old one (KeyframeError if none)."""
        line_set = self._line_set(line_set)
        if self._index(self._time(t), line_set) is None:
            raise KeyframeError(
                f"no keyframe at frame {_fmt_time(float(t))}{_in_set(line_set)} to replace; "
                f"{self._have()}"
            )
        return self.add(
            t,
            code,
            drawing,
            drawing_hash,
            report,
            line_set=line_set,
            model_fingerprint=model_fingerprint,
        )

    def remove(self, t: float, line_set: str = "") -> Keyframe:
        """Delete the keyframe of ``line_set`` at ``t`` and return it (KeyframeError if none)."""
        line_set = self._line_set(line_set)
        i = self._index(self._time(t), line_set)
        if i is None:
            raise KeyframeError(
                f"no keyframe at frame {_fmt_time(float(t))}{_in_set(line_set)}; {self._have()}"
            )
        return self._keys.pop(i)

    def _have(self) -> str:
        if not self._keys:
            return "there are no keyframes"
        return "keyframes are at " + ", ".join(
            _fmt_time(k.time) + (f" ({k.line_set})" if k.line_set else "") for k in self._keys
        )

    # -- checks -------------------------------------------------------------------------------
    def check_z_dim(self, z_dim: int, source: str = "the model") -> None:
        """Raise KeyframeError unless every code has ``z_dim`` values (e.g. the model's)."""
        if self._z_dim is not None and self._keys and self._z_dim != int(z_dim):
            raise KeyframeError(
                f"keyframe codes have {self._z_dim} values but {source} uses {int(z_dim)} (z_dim); "
                "re-embed the keyframe drawings with this model"
            )
        if self._z_dim is None:
            self._z_dim = self._valid_z_dim(z_dim)

    def check_range(self, first: float, last: float, source: str = "the shot") -> None:
        """Raise KeyframeError if a keyframe lies outside ``[first, last]``."""
        for key in self._keys:
            check_time_in_range(key.time, first, last, source)

    def check_shot(self, seq) -> None:
        """Raise KeyframeError if a keyframe lies outside the time codes of ``seq`` (a Sequence)."""
        codes = seq.time_codes
        self.check_range(codes[0], codes[-1], str(getattr(seq, "path", "the shot")))

    # -- evaluation ---------------------------------------------------------------------------
    def codes_at(
        self, times, *, extrapolate: str | None = None, ease: bool | None = None
    ) -> np.ndarray:
        """Style codes at many time codes at once: (len(times), z_dim) float32.

        Linear interpolation between neighbouring keyframes (smoothstep-eased with ``ease``);
        outside them ``extrapolate`` ("hold" or "linear", default: this set's setting).
        """
        if not self._keys:
            raise KeyframeError(
                "no keyframes: add one (linestyle keyframes add STAGE --frame T --drawing D.png)"
            )
        if len({k.line_set for k in self._keys}) > 1:
            names = ", ".join(s or "default" for s in self.line_sets)
            raise KeyframeError(
                f"keyframes of several line sets ({names}): interpolate one set at a time "
                "(keys.of_set(name)) or render with line sets"
            )
        extrapolate = self.extrapolate if extrapolate is None else extrapolate
        if extrapolate not in EXTRAPOLATE:
            raise KeyframeError(f"extrapolate={extrapolate!r}: choose 'hold' or 'linear'")
        ease = self.ease if ease is None else bool(ease)
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(t)):
            raise KeyframeError("time codes must be finite")
        key_t = np.array(self.times, dtype=np.float64)
        key_z = self.codes.astype(np.float64)
        if len(key_t) == 1:
            return np.repeat(key_z, len(t), axis=0).astype(np.float32)
        seg = np.clip(np.searchsorted(key_t, t, side="right") - 1, 0, len(key_t) - 2)
        t0, t1 = key_t[seg], key_t[seg + 1]
        u = (t - t0) / (t1 - t0)
        inside = (u >= 0.0) & (u <= 1.0)
        if ease:
            u = np.where(inside, smoothstep(u), u)
        if extrapolate == "hold":
            u = np.clip(u, 0.0, 1.0)
        w = u[:, None]
        # (1−w)·z0 + w·z1 reproduces each keyframe's code exactly at w = 0 and w = 1.
        z = (1.0 - w) * key_z[seg] + w * key_z[seg + 1]
        return z.astype(np.float32)

    def at(
        self, t: float, *, extrapolate: str | None = None, ease: bool | None = None
    ) -> np.ndarray:
        """The style code at time code ``t``: (z_dim,) float32."""
        return self.codes_at([t], extrapolate=extrapolate, ease=ease)[0]

    __call__ = at

    # -- JSON ---------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "format": JSON_FORMAT,
            "version": JSON_VERSION,
            "z_dim": self.z_dim,
            "extrapolate": self.extrapolate,
            "ease": self.ease,
            "keyframes": [k.to_dict() for k in self._keys],
        }

    def to_json(self, indent: int | None = 2) -> str:
        """JSON text; float32 codes survive ``from_json`` bit for bit."""
        return json.dumps(self.to_dict(), indent=indent, default=_jsonable)

    @classmethod
    def from_dict(cls, data: Mapping, source: str = "keyframes") -> Keyframes:
        if not isinstance(data, Mapping) or data.get("format") != JSON_FORMAT:
            raise KeyframeError(
                f"{source}: not a linestyle keyframes file (format {JSON_FORMAT!r})"
            )
        version = data.get("version")
        if not isinstance(version, int) or version > JSON_VERSION:
            raise KeyframeError(
                f"{source}: keyframes format version {version!r} is newer than this linestyle "
                f"reads ({JSON_VERSION}); upgrade linestyle"
            )
        try:
            keys = cls(
                z_dim=data.get("z_dim"),
                extrapolate=data.get("extrapolate", "hold"),
                ease=bool(data.get("ease", False)),
            )
            for item in data.get("keyframes", []):
                keys.add(
                    item["time"],
                    item["code"],
                    item.get("drawing"),
                    item.get("drawing_hash"),
                    item.get("report"),
                    item.get("appearance"),
                    line_set=item.get("line_set") or "",
                    model_fingerprint=item.get("model_fingerprint"),
                )
        except KeyframeError as exc:
            raise KeyframeError(f"{source}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise KeyframeError(f"{source}: malformed keyframe entry ({exc})") from None
        return keys

    @classmethod
    def from_json(cls, text: str, source: str = "keyframes JSON") -> Keyframes:
        from .jsonio import parse_json

        data = parse_json(text, source, KeyframeError, advice="fix or re-save the keyframes")
        return cls.from_dict(data, source)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the JSON file atomically."""
        from .imaging import atomic_write

        path = Path(path)
        with atomic_write(path, "w") as handle:
            handle.write(self.to_json())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Keyframes:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise KeyframeError(f"{path}: cannot read keyframes ({exc.strerror})") from None
        return cls.from_json(text, str(path))
