"""Request validation and handling of the generate service, independent of ROS (node.py wraps it).

A request names content and style each either by library id (``walk``, ``proud``) or by a BVH path
under one of the allowed roots, plus the style intensity lambda, seed, DDIM steps and duration. Every problem is
answered with ``success=False`` and a message saying what is wrong; :meth:`GeneratorService.handle`
never raises. Without a trained, consistent checkpoint set every request is refused with
"generator not trained: run ..." rather than answered with noise.
"""

from __future__ import annotations

import math
import os
import threading
import time
import traceback
import uuid
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from human_motion import bvh as B
from human_motion import features as F
from human_motion.dataset import FPS
from human_motion.parts import PARTS, compose
from styleg1_common.geometry import smoothstep
from styleg1_common.paths import data_root, repo_root

from .blend import blend_embeddings, is_blend, parse_blend
from .pipeline import PRODUCT_SAMPLER, TRAIN_COMMANDS, GeneratorBundle, NotTrained, Sampler


class RequestError(ValueError):
    """A request the service refuses; the message is sent back to the client."""


@dataclass
class ServiceConfig:
    allowed_roots: list[Path] = field(default_factory=lambda: [data_root(), repo_root()])
    max_intensity: float = 5.0
    max_steps: int = 1000
    # how lambda becomes a sampling run (pipeline.Sampler: start from the content at 0.75, weight 2.25 lambda, a
    # 10-step schedule); a request's steps = 0 takes the sampler's
    sampler: Sampler = PRODUCT_SAMPLER
    min_content_s: float = 1.0
    min_style_s: float = 1.0
    max_bvh_bytes: int = B.DEFAULT_MAX_BYTES


@dataclass
class Request:
    content: str
    style: str
    style_intensity: float = 1.0
    seed: int = 0
    steps: int = 0
    duration_s: float = 0.0
    style_parts: str = ""  # "" whole body, "upper" or "lower" (human_motion.parts)


@dataclass
class ChangeRequest:
    """Regenerate a served motion from ``from_frame`` on at another intensity (and optionally another style)."""

    motion_id: str
    from_frame: int              # first frame (generator frame rate) that may change
    style_intensity: float
    style: str = ""              # "" = the motion's own style
    blend_frames: int = 10       # cross-fade from the running motion into the regenerated one (generator frames)


@dataclass
class Generation:
    """What a served motion was generated from, kept so that a live change can regenerate the rest of it from the
    same content, seed and sampler, with the latent tokens of the frames already executed held fixed."""

    motion_id: str
    content_label: str
    x: torch.Tensor                  # (1, T, 263) normalised content
    content_latent: torch.Tensor | None
    style_label: str
    embedding: torch.Tensor          # (E,)
    guidance: float
    seed: int
    steps: int
    style_parts: str
    z: torch.Tensor                  # (1, S, dz) the sampled latent
    features: np.ndarray | None = None   # (T, 263) raw, what was served
    joints: np.ndarray | None = None     # (T, 22, 3) generator frame, what was served

    @property
    def frames(self) -> int:
        return int(self.x.shape[1])


@dataclass
class Result:
    success: bool
    message: str
    positions: np.ndarray | None = None  # (T, 22, 3) REP-103 (x fwd, y left, z up), metres
    features: np.ndarray | None = None  # (T, 263) un-normalised
    fps: float = FPS
    generation_time_s: float = 0.0
    content: str = ""
    style: str = ""
    style_intensity: float = float("nan")
    seed: int = -1
    motion_id: str = ""          # the id a live change names the motion by (ChangeRequest.motion_id)

    @property
    def num_frames(self) -> int:
        return 0 if self.positions is None else int(self.positions.shape[0])


def canonical_style(name: str) -> str:
    """A style name of either data set's own vocabulary -> the unified library id (``tired`` -> ``exhausted``,
    ``old`` -> ``elderly``, ``childish`` -> ``youthful``, ``masculinity`` -> ``masculine``); case-insensitive.
    Unknown names are returned as given, so the caller's error lists the ids."""
    from human_motion.labels import DATASETS, STYLE_SYNONYMS

    n = name.strip().lower()
    for d in DATASETS:
        n = STYLE_SYNONYMS[d].get(n, n)
    return n


@dataclass
class _Motion:
    features: torch.Tensor  # (T, 263) normalised
    label: str
    latent: torch.Tensor | None = None  # library content latent (full length)
    embedding: torch.Tensor | None = None  # library style embedding


def crossfade(old: np.ndarray, new: np.ndarray, at: int, frames: int) -> np.ndarray:
    """``old`` before ``at``, a smoothstep cross-fade over ``frames``, then ``new`` (same shapes)."""
    w = np.ones(len(new))
    w[:at] = 0.0
    if frames > 0:
        w[at:at + frames] = smoothstep(np.arange(1, frames + 1) / (frames + 1))[:max(0, len(new) - at)]
    w = w.reshape(-1, *([1] * (np.ndim(new) - 1)))
    return ((1.0 - w) * np.asarray(old, dtype=np.float64) + w * np.asarray(new, dtype=np.float64)).astype(np.float32)


def looks_like_path(spec: str) -> bool:
    return spec.lower().endswith(".bvh") or "/" in spec or os.sep in spec or spec.startswith("~")


MODELS = ("proposed", "mcm_ldm", "motion_puzzle", "motion_diffuse")


def baseline_bundle(model: str, model_dir=None):
    """A table-2 baseline with a library: the contents of the generator's ``library.pt`` (normalised features; the
    baselines normalise with the same statistics) and styles of its own -- Motion Puzzle's mean body-part codes from
    ``library_motion_puzzle.pt`` (``python -m style_gen_node.library --model motion_puzzle``), MotionDiffuse's
    style labels (it is conditioned on labels, not on an exemplar)."""
    from .baselines import MotionDiffuseBundle, MotionPuzzleBundle
    from .pipeline import LIBRARY_FILE, default_model_dir

    d = Path(model_dir) if model_dir is not None else default_model_dir()
    b = (MotionPuzzleBundle if model == "motion_puzzle" else MotionDiffuseBundle).load(d)
    lib = {"contents": {}, "styles": {}}
    if (d / LIBRARY_FILE).is_file():
        lib["contents"] = torch.load(d / LIBRARY_FILE, map_location="cpu", weights_only=True)["contents"]
    if model == "motion_diffuse":
        lib["styles"] = {s: {"embedding": None} for s in b.styles}
        lib["contents"] = {k: v for k, v in lib["contents"].items() if k in b.contents}
        note = f"{len(lib['contents'])} contents, {len(lib['styles'])} style labels"
    else:
        sp = d / f"library_{model}.pt"
        own = torch.load(sp, map_location="cpu", weights_only=True) if sp.is_file() else None
        if own is not None and own.get("model_uid") == b.info.get("uid"):
            lib["styles"] = own["styles"]
            note = f"{len(lib['contents'])} contents, {len(lib['styles'])} styles"
        else:
            note = (f"{len(lib['contents'])} contents, no style library ({sp.name} "
                    f"{'built for another checkpoint' if own is not None else 'missing'}: run python -m "
                    f"style_gen_node.library --model {model}); BVH exemplars work")
    b.library = lib
    b.info["library"] = note
    return b


class GeneratorService:
    KEEP_GENERATIONS = 32  # served motions a live change can still name (each ~0.2 MB)

    def __init__(self, bundle: GeneratorBundle | None, config: ServiceConfig | None = None,
                 load_error: str | None = None) -> None:
        self.bundle = bundle
        self.config = config or ServiceConfig()
        self.roots = [Path(r).expanduser().resolve() for r in self.config.allowed_roots]
        self.lock = threading.Lock()  # one generation at a time; callers queue on it
        self.generations: OrderedDict[str, Generation] = OrderedDict()  # the last KEEP_GENERATIONS served
        if bundle is None:
            self.not_trained = f"generator not trained: {load_error or 'no checkpoints'}; run: {TRAIN_COMMANDS}"
        elif not bundle.trained:
            self.not_trained = (f"generator not trained: checkpoint(s) {', '.join(bundle.info.get('untrained', []))} in "
                                f"{bundle.info.get('model_dir')} are randomly initialised (flagged untrained); run: "
                                f"{TRAIN_COMMANDS}")
        else:
            self.not_trained = None

    @classmethod
    def from_model_dir(cls, model_dir=None, config: ServiceConfig | None = None, denoiser_file: str = "denoiser.pt",
                       model: str = "proposed"):
        """``model``: ``proposed`` (the denoiser ``denoiser_file``), ``mcm_ldm`` (the modulation-only baseline's
        denoiser) or a table-2 baseline, ``motion_puzzle`` / ``motion_diffuse`` (:mod:`style_gen_node.baselines`),
        so a user can run the paper's comparison live through the same service."""
        if model not in MODELS:
            raise ValueError(f"model {model!r}: expected one of {list(MODELS)}")
        try:
            if model in ("proposed", "mcm_ldm"):
                return cls(GeneratorBundle.load(model_dir, denoiser_file if model == "proposed" else
                                                "denoiser_mcm_ldm.pt"), config)
            return cls(baseline_bundle(model, model_dir), config)
        except NotTrained as e:
            return cls(None, config, load_error=str(e))

    # ------------------------------------------------------------------ validation
    def validate(self, req: Request) -> tuple[float, int, int, float]:
        """Scalar checks -> (guidance, seed, steps, duration); raises :class:`RequestError`."""
        c = self.config
        for name in ("content", "style"):
            v = getattr(req, name)
            if not isinstance(v, str) or not v.strip():
                raise RequestError(f"{name} is empty: give a library id or a BVH path")
        g = float(req.style_intensity)
        if not math.isfinite(g):
            raise RequestError(f"style_intensity is {g}: must be a finite number in [0, {c.max_intensity:g}]")
        if not 0.0 <= g <= c.max_intensity:
            raise RequestError(f"style_intensity {g:g} out of range [0, {c.max_intensity:g}]")
        seed = int(req.seed)
        if seed < 0:
            raise RequestError(f"seed {seed} must be >= 0")
        steps = int(req.steps) or c.sampler.steps
        if not 1 <= steps <= c.max_steps:
            raise RequestError(f"steps {steps} out of range [1, {c.max_steps}] (0 = default {c.sampler.steps})")
        if req.style_parts not in ("", *PARTS):
            raise RequestError(f"style_parts {req.style_parts!r}: expected '' (whole body) or one of {list(PARTS)}")
        dur = float(req.duration_s)
        if not math.isfinite(dur) or dur < 0.0:
            raise RequestError(f"duration_s {dur} must be finite and >= 0 (0 = the content's length)")
        return g, seed, steps, dur

    def _path(self, spec: str, role: str) -> Path:
        p = Path(spec).expanduser()
        if not p.is_absolute():
            p = repo_root() / p
        real = p.resolve()
        if not any(real == r or r in real.parents for r in self.roots):
            raise RequestError(f"{role} path {spec} is outside the allowed roots {[str(r) for r in self.roots]}")
        if not real.is_file():
            raise RequestError(f"{role} BVH {spec} not found")
        return real

    def _read_bvh(self, path: Path, role: str) -> np.ndarray:
        try:
            head = B.read_bvh(path, max_bytes=self.config.max_bvh_bytes)
            # a user joint map beside the file (clip.bvh -> clip.joints.json) wins over the known skeletons
            user_map = path.with_suffix(".joints.json")
            try:
                mapping = B.pick_mapping(head, user_map if user_map.is_file() else None)
                scale, up = B.detect_units_and_up(head, mapping)  # the data set's own files: cm, y up (tested)
            except ValueError as e:
                raise RequestError(f"{role} BVH {path}: {e}" + ("" if user_map.is_file() else
                                   f" in {user_map.name} beside it")) from e
            joints = B.load_bvh_smpl22(path, mapping=mapping, target_fps=FPS, unit_scale=scale, up_axis=up,
                                       max_bytes=self.config.max_bvh_bytes)
            if joints.shape[0] < 2:
                raise RequestError(f"{role} BVH {path} is too short: {joints.shape[0]} frame(s) at {FPS:g} fps")
            feats = F.extract_features(joints)
        except RequestError:
            raise
        except (B.BVHError, OSError, ValueError, KeyError, IndexError) as e:
            raise RequestError(f"{role} BVH {path} unreadable: {e}") from e
        if not np.isfinite(feats).all():
            raise RequestError(f"{role} BVH {path} gives non-finite motion features")
        return feats

    def resolve(self, spec: str, role: str) -> _Motion:
        """A library id or a BVH path -> the motion, or RequestError naming what is wrong."""
        b = self.bundle
        spec = spec.strip()
        if looks_like_path(spec):
            feats = self._read_bvh(self._path(spec, role), role)
            x = b.normalize(feats)
            label = spec
        else:
            lib = (b.library or {}).get("contents" if role == "content" else "styles", {})
            if role == "style" and spec not in lib:
                spec = canonical_style(spec)  # the data's own names ("tired", "old", "childish") too
            if spec not in lib:
                known = ", ".join(sorted(lib)) or "none (no library built; give a BVH path)"
                raise RequestError(f"unknown {role} id {spec!r}; library {role} ids: {known}")
            entry = lib[spec]
            if role == "style":
                emb = entry.get("embedding")
                return _Motion(torch.empty(0, 263), spec, embedding=None if emb is None else emb.float())
            return _Motion(entry["features"].float(), spec, latent=entry["latent"].float())
        need = self.config.min_content_s if role == "content" else self.config.min_style_s
        if x.shape[0] < need * FPS:
            raise RequestError(f"{role} BVH {spec} is too short: {x.shape[0] / FPS:.2f} s, need at least {need:g} s")
        return _Motion(x, label)

    def resolve_style(self, spec: str) -> _Motion:
        """A style id, a BVH path, or a blend of them (``proud*0.7 + tired*0.3``, :mod:`style_gen_node.blend`)."""
        if not is_blend(spec):
            return self.resolve(spec, "style")
        try:
            parts = parse_blend(spec)
        except ValueError as e:
            raise RequestError(str(e)) from e
        b = self.bundle
        embs, labels = [], []
        for name, w in parts:
            m = self.resolve(name, "style")
            embs.append(m.embedding if m.embedding is not None else b.style_embedding(m.features).cpu())
            labels.append(f"{m.label}*{w:.2f}")
        return _Motion(torch.empty(0, 263), " + ".join(labels), embedding=blend_embeddings(embs, [w for _, w in parts]))

    # ------------------------------------------------------------------ handling
    def handle(self, req: Request) -> Result:
        t0 = time.perf_counter()
        try:
            g, seed, steps, dur = self.validate(req)
            if self.not_trained:
                raise RequestError(self.not_trained)
            with self.lock:
                return self._generate(req, g, seed, steps, dur, t0)
        except RequestError as e:
            return Result(False, str(e), generation_time_s=time.perf_counter() - t0)
        except Exception as e:  # noqa: BLE001 - the service must keep serving
            return Result(False, f"internal error: {type(e).__name__}: {e} ({traceback.format_exc(limit=2)})",
                          generation_time_s=time.perf_counter() - t0)

    def _generate(self, req: Request, g: float, seed: int, steps: int, dur: float, t0: float) -> Result:
        b = self.bundle
        labels_only = hasattr(b, "label_condition")  # MotionDiffuse-style: conditioned on labels, not an exemplar
        if labels_only and (looks_like_path(req.content) or looks_like_path(req.style) or is_blend(req.style)):
            raise RequestError("model motion_diffuse is conditioned on content and style labels: give library ids "
                               "(no BVH path or blend)")
        content = self.resolve(req.content, "content")
        style = self.resolve_style(req.style)
        T_avail = content.features.shape[0]
        T_max = b.max_frames
        notes = []
        if dur == 0.0:
            T = min(T_avail, T_max)
            if T_avail > T_max:
                notes.append(f"content cropped to the generator's maximum {T_max / FPS:g} s")
        else:
            T = int(round(dur * FPS))
            if T > T_max:
                raise RequestError(f"duration_s {dur:g} exceeds the generator's maximum {T_max / FPS:g} s")
            if T > T_avail:
                raise RequestError(f"duration_s {dur:g} is longer than the content ({T_avail / FPS:g} s)")
            if T < self.config.min_content_s * FPS:
                raise RequestError(f"duration_s {dur:g} is shorter than the minimum {self.config.min_content_s:g} s")
        x = content.features[:T][None]
        latent = content.latent[None] if content.latent is not None and T == T_avail else None
        if labels_only:
            emb = b.label_condition(content.label, style.label)[0]
        else:
            emb = style.embedding if style.embedding is not None else b.style_embedding(style.features)
        sampler = self.config.sampler

        def gen(lam: float) -> tuple[np.ndarray, np.ndarray, torch.Tensor | None]:
            if not hasattr(b, "stylize_latent"):  # a table-2 baseline: no latent to keep for a live change
                f, j = b.stylize(x, emb[None], lam, seed, sampler, steps)
                return (*self._finish(f, j, x, req.style_parts), None)
            z = b.stylize_latent(x, emb[None], lam, seed, sampler, steps, content_latent=latent)
            return (*self._finish_motion(z, x, req.style_parts), z)

        feats, joints, z = gen(g)
        if req.style_parts:
            notes.append(f"style on the {req.style_parts} body only")
        kind = b.info.get("kind")
        if kind == "motion_puzzle":
            msg = f"generated {T} frames ({T / FPS:g} s) by the Motion Puzzle-style baseline, style codes at {g:g}"
        elif kind == "motion_diffuse":
            msg = (f"generated {T} frames ({T / FPS:g} s) by the MotionDiffuse-style baseline from the labels "
                   f"({content.label}, {style.label}), lambda {g:g}, seed {seed}")
        else:
            how = (f"from the content noised to {sampler.start_at(g):g}, guidance weight {sampler.weight(g):g}"
                   if sampler.start > 0 else f"guidance weight {sampler.weight(g):g}")
            msg = f"generated {T} frames ({T / FPS:g} s) with {steps} DDIM steps, lambda {g:g} ({how}), seed {seed}"
        if notes:
            msg += "; " + "; ".join(notes)
        motion_id = self._remember(Generation("", content.label, x, latent, style.label, emb, g, seed, steps,
                                              req.style_parts, z, feats, joints))
        return Result(True, msg, B.generator_to_rep103(joints).astype(np.float32), feats.astype(np.float32), FPS,
                      time.perf_counter() - t0, content.label, style.label, g, seed, motion_id=motion_id)

    def _finish_motion(self, z: torch.Tensor, x: torch.Tensor, style_parts: str) -> tuple[np.ndarray, np.ndarray]:
        """A sampled latent -> (raw features (T, 263), joints (T, 22, 3), generator frame), part-wise style applied."""
        return self._finish(*self.bundle.serve(z, x.shape[1], self.config.sampler), x, style_parts)

    def _finish(self, feats: torch.Tensor, joints: torch.Tensor, x: torch.Tensor,
                style_parts: str) -> tuple[np.ndarray, np.ndarray]:
        b = self.bundle
        feats, joints = feats[0].cpu().numpy(), joints[0].cpu().numpy()
        if style_parts:
            # part-wise style: the content's features outside the styled part (human_motion.parts)
            raw_content = b.stats.denormalize(x[0].cpu().numpy().astype(np.float64))
            feats = compose(raw_content, feats.astype(np.float64), style_parts)
            joints = F.joints_from_features(feats)
        if not (np.isfinite(feats).all() and np.isfinite(joints).all()):
            raise RequestError("generation produced non-finite values (checkpoint broken?)")
        return feats, joints

    def _remember(self, g: Generation) -> str:
        g.motion_id = f"gen-{uuid.uuid4().hex[:12]}"
        self.generations[g.motion_id] = g
        while len(self.generations) > self.KEEP_GENERATIONS:
            self.generations.popitem(last=False)
        return g.motion_id

    # ------------------------------------------------------------------ live change
    def change(self, req: ChangeRequest) -> Result:
        """Regenerate motion ``req.motion_id`` from ``req.from_frame`` on at intensity ``req.style_intensity`` (and
        style ``req.style`` if given): same content, seed and sampler, the latent tokens that write only frames before
        ``from_frame`` held fixed (inpainting), so the new motion agrees with what has been executed. The result is the
        served motion up to ``from_frame`` exactly, then a ``blend_frames`` smoothstep cross-fade of the joint
        positions into the regenerated one: the retargeter then solves its IK (with self-collision avoidance) through
        the transition, instead of a joint-space blend of two robot references passing an arm through a hip
        (measured: 6 of 128 such G1 blends infeasible). Never raises."""
        t0 = time.perf_counter()
        try:
            g = float(req.style_intensity)
            c = self.config
            if not math.isfinite(g) or not 0.0 <= g <= c.max_intensity:
                raise RequestError(f"style_intensity {g} must be a finite number in [0, {c.max_intensity:g}]")
            if self.not_trained:
                raise RequestError(self.not_trained)
            with self.lock:
                old = self.generations.get(str(req.motion_id))
                if old is None:
                    raise RequestError(f"motion {req.motion_id!r} was not generated by this node (it keeps the last "
                                       f"{self.KEEP_GENERATIONS} it served)")
                if old.z is None:
                    raise RequestError(f"motion {old.motion_id} was made by a baseline without a latent to keep: a "
                                       "live change needs the proposed model (model:=proposed)")
                T = old.frames
                k = int(req.from_frame)
                if not 1 <= k <= T - 2:
                    raise RequestError(f"from_frame {k} leaves nothing to change: the motion has {T} frames "
                                       f"({T / FPS:.2f} s)")
                nb = int(req.blend_frames)
                if not 0 <= nb <= T:
                    raise RequestError(f"blend_frames {nb} must be in [0, {T}]")
                style_label, emb = old.style_label, old.embedding
                if str(req.style).strip():
                    st = self.resolve_style(str(req.style))
                    if st.embedding is None and not st.features.shape[0]:
                        raise RequestError(f"style {req.style!r} has no embedding for this model")
                    b = self.bundle
                    emb = st.embedding if st.embedding is not None else b.style_embedding(st.features)
                    style_label = st.label
                last = self.bundle.last_frame_of_tokens(T)
                keep = None
                kept = 0
                if last is not None:
                    mask = torch.as_tensor(last < k)
                    kept = int(mask.sum())
                    keep = (old.z, mask) if kept else None
                z = self.bundle.stylize_latent(old.x, emb[None], g, old.seed, c.sampler, old.steps,
                                               content_latent=old.content_latent, keep=keep)
                feats, joints = self._finish_motion(z, old.x, old.style_parts)
                feats, joints = crossfade(old.features, feats, k, nb), crossfade(old.joints, joints, k, nb)
                motion_id = self._remember(Generation("", old.content_label, old.x, old.content_latent, style_label,
                                                      emb, g, old.seed, old.steps, old.style_parts, z, feats, joints))
            msg = (f"regenerated {old.motion_id} from frame {k} ({k / FPS:.2f} s) of {T} at lambda {g:g}"
                   f"{'' if style_label == old.style_label else f', style {style_label}'}; "
                   + (f"{kept} latent tokens before it kept" if last is not None else
                      "latent not aligned in time: nothing kept, the splice alone joins the motions"))
            return Result(True, msg, B.generator_to_rep103(joints).astype(np.float32), feats.astype(np.float32), FPS,
                          time.perf_counter() - t0, old.content_label, style_label, g, old.seed, motion_id=motion_id)
        except RequestError as e:
            return Result(False, str(e), generation_time_s=time.perf_counter() - t0)
        except Exception as e:  # noqa: BLE001 - the service must keep serving
            return Result(False, f"internal error: {type(e).__name__}: {e} ({traceback.format_exc(limit=2)})",
                          generation_time_s=time.perf_counter() - t0)
