"""Render training crops in the simulator and train the compact encoder (image CNN + text projection).

    nice -n 10 .venv/bin/python scripts/train_compact_encoder.py \
        --out mapping/language/encoders/weights/compact_v3.safetensors

Steps: (1) render random views of all four scenes and cut labelled crops (:mod:`sim.crops`);
(2) embed every class's training texts once with the frozen MiniLM; (3) train the image tower and
the text projection with a CLIP-style symmetric InfoNCE loss over all classes (one text sampled per
class per step) plus a binary cross-entropy on LERF's relevancy logit (the crop's own text above the
canonical negatives, the other objects' texts below them), the projection kept near the identity
so that unseen phrasings (the evaluation queries are object names, never training texts) keep
MiniLM's neighbourhoods; (4) evaluate on the
crops of held-out views: retrieval of the object's scene name among the scene's queried names, and
LERF relevancy against the canonical negatives. Writes the weights and ``<out>.json`` (metrics).
Everything is seeded; re-running with the same arguments reproduces the data and the schedule.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from safetensors import safe_open
from safetensors.torch import load_file

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hardware.config import load_robot_config  # noqa: E402
from mapping.language.encoders.compact import (  # noqa: E402
    CHANNELS,
    INPUT_SIZE,
    MINILM_DIM,
    CompactEncoder,
    ImageTower,
    load_minilm,
    save_weights,
)
from sim.crops import (  # noqa: E402
    GENERIC_KEY,
    GENERIC_PHRASES,
    CropSet,
    build_classes,
    concat,
    object_key,
    render_crops,
)
from sim.eval_views import evaluate_views, summarize  # noqa: E402
from sim.scene import REQUIRED_OBJECTS, load_scene, scene_names  # noqa: E402

LERF_TEMPERATURE = 10.0


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def augment(x: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    """Photometric and flip augmentation of a batch (B, 3, S, S) in [0, 1]: lighting and white balance
    beyond what the rendered light changes cover, and sensor noise."""
    B = x.shape[0]
    flip = torch.rand(B, generator=g) < 0.5
    x = torch.where(flip.view(B, 1, 1, 1), x.flip(3), x)
    gain = torch.empty(B, 1, 1, 1).uniform_(0.7, 1.3, generator=g)
    wb = torch.empty(B, 3, 1, 1).uniform_(0.9, 1.1, generator=g)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    contrast = torch.empty(B, 1, 1, 1).uniform_(0.75, 1.25, generator=g)
    x = (x - mean) * contrast + mean
    x = x * gain * wb + torch.randn(x.shape, generator=g) * 0.02
    return x.clamp_(0, 1)


def to_tensor(images: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(images).permute(0, 3, 1, 2).float().div_(255.0)


def class_text_matrix(text_emb: torch.Tensor, proj: torch.Tensor, text_idx: list[list[int]], pick=None):
    """(C, D) normalised class embeddings: one sampled text per class (``pick``) or the class mean."""
    z = F.normalize(text_emb @ proj.T, dim=-1)
    if pick is None:
        return F.normalize(torch.stack([z[i].mean(0) for i in text_idx]), dim=-1)
    return z[pick]


def relevancy(img: torch.Tensor, q: torch.Tensor, neg: torch.Tensor) -> torch.Tensor:
    """LERF relevancy: min over negatives of softmax(T [img.q, img.neg_i])_0. img (N, D), q (Q, D),
    neg (K, D) -> (N, Q)."""
    sq = (img @ q.T).unsqueeze(-1)  # (N, Q, 1)
    sn = (img @ neg.T).unsqueeze(1)  # (N, 1, K)
    p = torch.sigmoid(LERF_TEMPERATURE * (sq - sn))  # 2-way softmax, first entry
    return p.min(dim=-1).values


def negatives(text_emb: torch.Tensor, proj: torch.Tensor, idx: list[int]) -> torch.Tensor:
    """(K, D) projected, normalised canonical negatives ("object", "things", ...)."""
    return F.normalize(text_emb[idx] @ proj.T, dim=-1)


def relevancy_loss(
    f: torch.Tensor, t: torch.Tensor, neg: torch.Tensor, target: torch.Tensor, below: torch.Tensor
) -> torch.Tensor:
    """Binary cross-entropy on LERF's relevancy logit 10 (f.t - max_k f.neg_k), the quantity a query
    thresholds: a crop's own object text above the canonical negatives, the object texts in ``below``
    (B, C) bool below them (``--negatives``: its scene's other objects, or every object but its
    look-alikes). Look-alikes are never pushed below: the kitchen's red mug and the workspace's "red
    coffee mug" are the same thing to a query, and pushing each below the other's texts drove the
    held-out "red mug" relevancy from 0.70 to 0.46.
    InfoNCE alone ranks the classes but leaves the negatives far from all object crops, so any object
    name scored > 0.5 on any object's crop. f (B, D), t (C, D) object texts, neg (K, D),
    target (B, C) one-hot (all zero for background crops)."""
    logit = LERF_TEMPERATURE * (f @ t.T - (f @ neg.T).max(1, keepdim=True).values)  # (B, C)
    pos = target > 0
    loss_pos = F.softplus(-logit[pos]).mean() if pos.any() else logit.sum() * 0
    # The hardest few other objects per crop: most of the C - 1 are easy and would dilute the mean.
    hard = logit.masked_fill(pos | ~below, -1e4).topk(5, dim=1).values
    return loss_pos + F.softplus(hard).mean()


def lookalikes(text_emb: torch.Tensor, text_idx: list[list[int]], threshold: float) -> torch.Tensor:
    """(C, C) bool: classes whose mean MiniLM text embeddings have a cosine >= ``threshold`` (the
    kitchen's "red mug" and the workspace's "coffee mug", 0.96): a query cannot tell them apart, so
    neither is a negative of the other."""
    mean = F.normalize(torch.stack([text_emb[i].mean(0) for i in text_idx]), dim=-1)
    return mean @ mean.T >= threshold


def shared_texts(text_emb: torch.Tensor, text_idx: list[list[int]], threshold: float = 0.95) -> torch.Tensor:
    """(C, T) bool: text t (nearly) equals one of class c's own texts. Generated visual phrases
    repeat across classes ("red box"); a crop cannot be pushed below a text it is also pulled to."""
    return torch.stack([(text_emb @ text_emb[i].T).max(1).values >= threshold for i in text_idx])


def evaluate(model, proj, minilm, data: CropSet, classes, scenes) -> dict:
    """Held-out metrics (see the module docstring), per scene and overall."""
    model.eval()
    with torch.inference_mode():
        feats = []
        for i in range(0, len(data.label), 1024):
            feats.append(F.normalize(model(to_tensor(data.images[i : i + 1024])), dim=-1))
        img = torch.cat(feats)

        def enc(texts):
            e = minilm.encode(texts, convert_to_tensor=True, normalize_embeddings=True).float()
            return F.normalize(e @ proj.T, dim=-1)

        neg = enc(list(GENERIC_PHRASES))
        out: dict = {"scenes": {}}
        tot = {"n": 0, "top1": 0, "rel": 0, "other": 0, "bg_n": 0, "bg_ok": 0}
        for si, scene in enumerate(scenes):
            names = REQUIRED_OBJECTS[scene.name]
            q = enc(names)
            key_to_q = {c.key: names.index(c.query) for c in classes if c.query in names}
            cls_q = torch.tensor([key_to_q.get(c.key, -1) for c in classes])
            m = torch.from_numpy(data.scene == si)
            qi = cls_q[torch.from_numpy(data.label)]
            obj = m & (qi >= 0)
            sims = img[obj] @ q.T
            top1 = (sims.argmax(1) == qi[obj]).float()
            rel = relevancy(img[obj], q, neg)
            rel_ok = (rel[torch.arange(len(rel)), qi[obj]] > 0.5).float()
            # Cross-object false positives: another queried name scores > 0.5 on an object's crop.
            rel_other = rel.scatter(1, qi[obj][:, None], 0.0).max(1).values
            other_ok = (rel_other < 0.5).float()
            bg = m & torch.from_numpy(data.generic)
            bg_rel = relevancy(img[bg], q, neg).max(1).values
            per_obj = {
                n: float(top1[qi[obj] == j].mean()) for j, n in enumerate(names) if (qi[obj] == j).any()
            }
            out["scenes"][scene.name] = {
                "object_crops": int(obj.sum()),
                "name_top1": float(top1.mean()),
                "name_relevancy_gt_0.5": float(rel_ok.mean()),
                "other_names_relevancy_lt_0.5": float(other_ok.mean()),
                "background_crops": int(bg.sum()),
                "background_max_relevancy_lt_0.5": float((bg_rel < 0.5).float().mean()),
                "name_top1_per_object": per_obj,
            }
            tot["n"] += int(obj.sum())
            tot["top1"] += float(top1.sum())
            tot["rel"] += float(rel_ok.sum())
            tot["other"] += float(other_ok.sum())
            tot["bg_n"] += int(bg.sum())
            tot["bg_ok"] += float((bg_rel < 0.5).sum())
        # Training-task accuracy: the crop's class among all classes (mean of its training texts).
        texts = [t for c in classes for t in c.texts]
        z = enc(texts)
        idx, k = [], 0
        for c in classes:
            idx.append(list(range(k, k + len(c.texts))))
            k += len(c.texts)
        cm = F.normalize(torch.stack([z[i].mean(0) for i in idx]), dim=-1)
        pred = (img @ cm.T).argmax(1)
        out["class_top1_all_classes"] = float((pred == torch.from_numpy(data.label)).float().mean())
        out["name_top1"] = tot["top1"] / max(tot["n"], 1)
        out["name_relevancy_gt_0.5"] = tot["rel"] / max(tot["n"], 1)
        out["other_names_relevancy_lt_0.5"] = tot["other"] / max(tot["n"], 1)
        out["background_max_relevancy_lt_0.5"] = tot["bg_ok"] / max(tot["bg_n"], 1)
        out["object_crops"], out["background_crops"] = tot["n"], tot["bg_n"]
        out["by_distance"] = by_distance(img, enc, data, classes, scenes, neg)
    model.train()
    return out


DISTANCE_BINS_M = ((0.0, 2.0), (2.0, 3.2), (3.2, 4.5), (4.5, 99.0))


def by_distance(img, enc, data: CropSet, classes, scenes, neg) -> dict:
    """Object-crop metrics of the scenes' queried names by camera-to-object distance (all scenes)."""
    qi = torch.full((len(data.label),), -1)
    q_all, offset = [], 0
    for si, scene in enumerate(scenes):  # one (15 * n_scenes, D) name matrix; a crop ranks its scene's
        names = REQUIRED_OBJECTS[scene.name]
        q_all.append(enc(names))
        key_to_q = {c.key: names.index(c.query) for c in classes if c.query in names}
        cls_q = torch.tensor([key_to_q.get(c.key, -1) for c in classes])
        m = torch.from_numpy(data.scene == si)
        lab_q = cls_q[torch.from_numpy(data.label)]
        qi[m & (lab_q >= 0)] = lab_q[m & (lab_q >= 0)] + offset
        offset += len(names)
    q = torch.cat(q_all)
    span = torch.tensor([len(REQUIRED_OBJECTS[s.name]) for s in scenes]).cumsum(0)
    dist = torch.from_numpy(np.nan_to_num(data.distance, nan=-1.0))
    out = {}
    for lo, hi in DISTANCE_BINS_M:
        m = (qi >= 0) & (dist >= lo) & (dist < hi)
        if not m.any():
            continue
        own = qi[m]
        scene_of = torch.bucketize(own, span, right=True)  # the crop's scene: its names' block
        start = torch.cat([torch.zeros(1, dtype=span.dtype), span])[scene_of]
        rel = relevancy(img[m], q, neg)
        sims = img[m] @ q.T
        cols = torch.arange(q.shape[0])[None]
        in_scene = (cols >= start[:, None]) & (cols < span[scene_of][:, None])
        rows = torch.arange(len(own))
        top1 = (sims.masked_fill(~in_scene, -9).argmax(1) == own).float().mean()
        rel_own = rel[rows, own]
        other = rel.masked_fill(~in_scene, 0).scatter(1, own[:, None], 0.0).max(1).values
        out[f"{lo:g}-{hi:g} m"] = {
            "object_crops": int(m.sum()),
            "name_top1": float(top1),
            "name_relevancy_gt_0.5": float((rel_own > 0.5).float().mean()),
            "name_relevancy_mean": float(rel_own.mean()),
            "other_names_relevancy_lt_0.5": float((other < 0.5).float().mean()),
        }
    return out


def view_evaluation(weights: Path, robot, scenes, args) -> dict:
    """Whole-pyramid metrics (:mod:`sim.eval_views`) of ``weights`` on ``args.view_eval`` new views per
    scene (seeds of their own, never rendered for training)."""
    if args.view_eval <= 0:
        return {}
    encoder = CompactEncoder(weights)
    results = []
    for i, scene in enumerate(scenes):
        t0 = time.time()
        results += evaluate_views(
            encoder,
            scene,
            robot,
            args.view_eval,
            seed=10_000 + args.seed * 100 + i,
            max_distance_m=args.max_distance,
        )
        log(f"view evaluation: {scene.name} in {time.time() - t0:.0f} s")
    out = summarize(results, robot.language.found_threshold)
    if out.get("n"):
        log(
            f"view evaluation: {out['n']} object views, own >= threshold {out['own_ge_threshold']:.3f}, "
            f"other >= 0.5 {out['other_ge_0.5']:.3f}, false alarms {out['false_alarm_rate']:.3f}, "
            f"absent names {out['absent_false_alarm_rate']:.3f}"
        )
    return out


def load_crops(path: Path) -> CropSet:
    z = np.load(path)
    fields = {k: z[k] for k in z.files if k != "scene_names"}
    fields.setdefault("distance", np.full(len(fields["label"]), np.nan, np.float32))  # older caches
    return CropSet(**fields, scene_names=list(z["scene_names"]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, type=Path, help="weights file to write (.safetensors)")
    ap.add_argument("--views", type=int, default=1000, help="rendered views per scene")
    ap.add_argument("--heldout", type=float, default=0.15, help="fraction of each scene's views held out")
    ap.add_argument(
        "--max-distance", type=float, default=5.0, help="aimed views look at their object from 0.8 m to this"
    )
    ap.add_argument(
        "--see-queried",
        type=int,
        default=0,
        help="re-aim a view aimed at a queried object up to this many times until the object shows "
        "(sim/crops.py random_views; 0: aim once, as for the bundled v3)",
    )
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument(
        "--proj-reg", type=float, default=1.0, help="weight of ||W - I||^2 on the text projection"
    )
    ap.add_argument(
        "--rel-weight",
        type=float,
        default=1.0,
        help="weight of the LERF-relevancy loss (own text above the canonical negatives, others below)",
    )
    ap.add_argument(
        "--channels",
        default=",".join(map(str, CHANNELS)),
        help="image tower stage widths, comma-separated (default %(default)s)",
    )
    ap.add_argument(
        "--negatives",
        choices=("scene", "all"),
        default="scene",
        help="object texts the relevancy loss pushes below a crop's: its scene's other objects (v3), or "
        "also every other scene's object but its look-alikes (--lookalike) and texts equal to its own",
    )
    ap.add_argument(
        "--lookalike",
        type=float,
        default=0.8,
        help="with --negatives all: classes whose mean text embeddings have at least this cosine are not "
        "each other's negatives",
    )
    ap.add_argument("--seed", type=int, default=0)
    # One thread by default: on a shared, oversubscribed CPU two spinning OpenMP threads made a step
    # 10x slower than one (measured: 6 s vs 0.6 s per batch of 256).
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    ap.add_argument(
        "--data", type=Path, help="cache of the rendered crops (.npz): loaded if present, else written"
    )
    ap.add_argument(
        "--view-eval",
        type=int,
        default=100,
        help="views per scene for the whole-pyramid evaluation (sim/eval_views.py; 0: skip)",
    )
    ap.add_argument(
        "--eval-weights",
        type=Path,
        help="evaluate this weights file on the held-out crops (metrics as JSON) instead of training",
    )
    args = ap.parse_args(argv)
    t_start = time.time()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    robot = load_robot_config()
    scenes = [load_scene(n) for n in scene_names()]
    classes = build_classes(scenes)
    log(f"{len(classes)} classes, {sum(len(c.texts) for c in classes)} training texts")

    if args.data is not None and args.data.is_file():
        data = load_crops(args.data)
        if data.scene_names != [s.name for s in scenes]:
            raise SystemExit(f"{args.data}: scenes {data.scene_names}, expected {[s.name for s in scenes]}")
        log(f"loaded {len(data.label)} crops from {args.data}")
    else:
        sets = []
        for i, scene in enumerate(scenes):
            t0 = time.time()
            sets.append(
                render_crops(
                    scene,
                    robot,
                    classes,
                    args.views,
                    seed=args.seed * 100 + i,
                    size=INPUT_SIZE,
                    heldout_fraction=args.heldout,
                    max_distance_m=args.max_distance,
                    view_offset=i * args.views,
                    see_queried=args.see_queried,
                    progress=lambda k, s=scene.name: log(f"  {s}: {k}/{args.views} views"),
                )  # fmt: skip
            )
            log(f"{scene.name}: {len(sets[-1].label)} crops in {time.time() - t0:.0f} s")
        data = concat(sets)
        if args.data is not None:
            args.data.parent.mkdir(parents=True, exist_ok=True)
            np.savez(args.data, **{k: v for k, v in vars(data).items()})
    t_data = time.time() - t_start
    train, held = data.subset(~data.heldout), data.subset(data.heldout)
    log(f"crops: {len(train.label)} train, {len(held.label)} held out; data {t_data:.0f} s")

    minilm = load_minilm()
    if args.eval_weights is not None:
        state = load_file(str(args.eval_weights))
        with safe_open(str(args.eval_weights), "pt") as f:
            model = ImageTower(MINILM_DIM, tuple(int(c) for c in f.metadata()["channels"].split(",")))
        model.load_state_dict({k[len("image.") :]: v for k, v in state.items() if k.startswith("image.")})
        ev = evaluate(model, state["text_proj.weight"], minilm, held, classes, scenes)
        ev["views"] = view_evaluation(args.eval_weights, robot, scenes, args)
        print(json.dumps(ev, indent=1))
        return 0
    texts = [t for c in classes for t in c.texts]
    text_emb = minilm.encode(texts, convert_to_tensor=True, normalize_embeddings=True).float().clone()
    text_idx, k = [], 0
    for c in classes:
        text_idx.append(list(range(k, k + len(c.texts))))
        k += len(c.texts)
    generic = next(i for i, c in enumerate(classes) if c.key == GENERIC_KEY)
    is_object = torch.tensor([not c.key.startswith("background:") for c in classes])
    key_index = {c.key: i for i, c in enumerate(classes)}
    in_scene = torch.zeros(len(scenes), len(classes), dtype=torch.bool)  # (S, C): a class of the scene
    for si, scene in enumerate(scenes):
        in_scene[si, [key_index[object_key(o)] for o in scene.objects]] = True

    if args.negatives == "all":
        alike = lookalikes(text_emb, text_idx, args.lookalike)  # (C, C)
        shared = shared_texts(text_emb, text_idx)  # (C, T)
        pairs = (int(alike[is_object][:, is_object].sum()) - int(is_object.sum())) // 2
        log(f"negatives: every object but {pairs} look-alike pairs (cosine >= {args.lookalike})")

    model = ImageTower(MINILM_DIM, tuple(int(c) for c in args.channels.split(",")))
    proj = torch.nn.Parameter(torch.eye(MINILM_DIM))
    logit_scale = torch.nn.Parameter(torch.tensor(math.log(1 / 0.07)))
    opt = torch.optim.AdamW(
        [
            {"params": model.parameters(), "weight_decay": 1e-4},
            {"params": [proj, logit_scale], "weight_decay": 0.0, "lr": args.lr / 10},
        ],
        lr=args.lr,
    )
    n = len(train.label)
    steps_per_epoch = n // args.batch
    total = steps_per_epoch * args.epochs
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=[args.lr, args.lr / 10], total_steps=total, pct_start=0.1
    )
    # Class-balanced sampling (weights 1/sqrt(class count)) so that rare objects are seen often enough.
    counts = np.bincount(train.label, minlength=len(classes)).astype(float)
    w = 1.0 / np.sqrt(counts[train.label])
    w /= w.sum()
    rng = np.random.default_rng(args.seed)
    g = torch.Generator().manual_seed(args.seed)
    eye = torch.eye(MINILM_DIM)
    t_train0 = time.time()
    step = 0
    for epoch in range(args.epochs):
        loss_sum = 0.0
        for _ in range(steps_per_epoch):
            b = rng.choice(n, args.batch, p=w)
            x = augment(to_tensor(train.images[b]), g)
            lab = torch.from_numpy(train.label[b])
            gen = torch.from_numpy(train.generic[b])
            pick = torch.tensor([ti[rng.integers(len(ti))] for ti in text_idx])
            t = class_text_matrix(text_emb, proj, text_idx, pick)  # (C, D)
            f = F.normalize(model(x), dim=-1)
            logits = logit_scale.exp().clamp(max=100) * f @ t.T  # (B, C)
            target = F.one_hot(lab, len(classes)).float()
            # Background crops: their region's phrases and the generic phrases are both positives.
            target[gen] = 0.5 * target[gen] + 0.5 * F.one_hot(torch.tensor(generic), len(classes)).float()
            loss_i2t = -(target * logits.log_softmax(1)).sum(1).mean()
            # Text-to-image: each class present in the batch against all crops of the batch.
            present = target.sum(0) > 0
            tl = logits.T[present].log_softmax(1)  # (P, B)
            tp = target.T[present]
            loss_t2i = -((tp * tl).sum(1) / tp.sum(1)).mean()
            below = in_scene[torch.from_numpy(train.scene[b])]  # (B, C)
            if args.negatives == "all":  # the scene's others still: a query must tell them apart
                below = below | (~alike[lab] & ~shared[lab][:, pick])
            loss_rel = relevancy_loss(f, t[is_object], negatives(text_emb, proj, text_idx[generic]),
                                      target[:, is_object], below[:, is_object])  # fmt: skip
            loss = (
                0.5 * (loss_i2t + loss_t2i)
                + args.rel_weight * loss_rel
                + args.proj_reg * ((proj - eye) ** 2).sum()
            )
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            loss_sum += float(loss.detach())
            step += 1
            if step % 50 == 0:
                el = time.time() - t_train0
                log(
                    f"  step {step}/{total} loss {float(loss.detach()):.3f} ({el:.0f} s, "
                    f"eta {el / step * (total - step):.0f} s)"
                )
        ev = evaluate(model, proj.detach(), minilm, held, classes, scenes)
        log(
            f"epoch {epoch + 1}/{args.epochs}: loss {loss_sum / steps_per_epoch:.3f}; held out: name top-1 "
            f"{ev['name_top1']:.3f}, relevancy>0.5 {ev['name_relevancy_gt_0.5']:.3f}, background ok "
            f"{ev['background_max_relevancy_lt_0.5']:.3f}, class top-1 {ev['class_top1_all_classes']:.3f}"
        )
    t_train = time.time() - t_train0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {k: str(v) for k, v in (("seed", args.seed), ("views_per_scene", args.views),
                                    ("max_distance_m", args.max_distance),
                                    ("negatives", args.negatives))}  # fmt: skip
    save_weights(args.out, model.eval(), proj.detach(), meta)
    report = {
        "weights": args.out.name,
        "weights_bytes": args.out.stat().st_size,
        "image_tower_params": sum(p.numel() for p in model.parameters()),
        "text_projection_params": proj.numel(),
        "classes": len(classes),
        "training_texts": len(texts),
        "train_crops": len(train.label),
        "heldout_crops": len(held.label),
        "views_per_scene": args.views,
        "max_distance_m": args.max_distance,
        "heldout_fraction": args.heldout,
        "epochs": args.epochs,
        "negatives": args.negatives,
        "lookalike": args.lookalike if args.negatives == "all" else None,
        "steps": total,
        "batch": args.batch,
        "data_seconds": round(t_data, 1),
        "train_seconds": round(t_train, 1),
        "total_seconds": round(time.time() - t_start, 1),
        "final_logit_scale": float(logit_scale.exp()),
        "projection_dist_from_identity": float((proj - eye).norm()),
        "heldout": ev,
        "views": view_evaluation(args.out, robot, scenes, args),
        "class_texts": {c.key: list(c.texts) for c in classes},
    }
    Path(str(args.out.with_suffix("")) + ".json").write_text(json.dumps(report, indent=1) + "\n")
    log(
        f"wrote {args.out} ({report['weights_bytes'] / 1e6:.2f} MB) and its report; "
        f"total {report['total_seconds']:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
